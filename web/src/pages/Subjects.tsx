// Subjects (pseudonymous codes): list, add, edit, delete.
import { useState, type FormEvent } from "react";
import { Link } from "react-router";
import { ApiError, FORM, problemsByField } from "../api/client";
import type { Page, Subject } from "../api/types";
import { useAuth } from "../auth";
import { Field, FieldErrors } from "../components/Field";
import { ErrorNote } from "../components/Layout";
import { SexField } from "../components/SexField";
import { useAsync } from "../hooks";
import { subjectFieldMap } from "../lib/fields";
import { fmtNumber } from "../lib/format";

interface Draft {
  code: string;
  height: string;
  mass: string;
  sex: string;
  birth_year: string;
  notes: string;
}

const EMPTY: Draft = { code: "", height: "", mass: "", sex: "", birth_year: "", notes: "" };

const numberOrNull = (s: string): number | null => (s.trim() === "" ? null : Number(s));

/** The subject body of a draft (empty fields as null; numbers as typed, checked by the API). */
export function subjectBody(d: Draft): Record<string, unknown> {
  return {
    code: d.code.trim(),
    height_m: numberOrNull(d.height),
    mass_kg: numberOrNull(d.mass),
    sex: d.sex.trim() || null,
    birth_year: numberOrNull(d.birth_year),
    notes: d.notes,
  };
}

const draftOf = (s: Subject): Draft => ({
  code: s.code,
  height: s.height_m?.toString() ?? "",
  mass: s.mass_kg?.toString() ?? "",
  sex: s.sex ?? "",
  birth_year: s.birth_year?.toString() ?? "",
  notes: s.notes,
});

export function SubjectsPage() {
  const { api } = useAuth();
  const list = useAsync(() => api.get<Page<Subject>>("/subjects", { limit: 200 }), [api]);
  const [draft, setDraft] = useState<Draft>(EMPTY);
  const [editing, setEditing] = useState<Subject | null>(null);
  const [errors, setErrors] = useState<Record<string, string[]>>({});
  const [note, setNote] = useState<string | null>(null);

  const set = (k: keyof Draft) => (e: { target: { value: string } }) => setDraft({ ...draft, [k]: e.target.value });

  const submit = async (e: FormEvent) => {
    e.preventDefault();
    setErrors({});
    setNote(null);
    try {
      if (editing) {
        await api.patch<Subject>(`/subjects/${editing.id}`, subjectBody(draft));
        setNote(`Subject ${draft.code} saved.`);
      } else {
        await api.post<Subject>("/subjects", subjectBody(draft));
        setNote(`Subject ${draft.code} added.`);
      }
      setDraft(EMPTY);
      setEditing(null);
      list.reload();
    } catch (err) {
      if (err instanceof ApiError && err.problems.length) setErrors(problemsByField(err.problems, subjectFieldMap));
      else if (err instanceof ApiError && err.status === 409) setErrors({ subject_code: [err.detail] });
      else setErrors({ [FORM]: [(err as Error).message] });
    }
  };

  const remove = async (s: Subject) => {
    if (!window.confirm(`Delete subject ${s.code}?`)) return;
    try {
      await api.delete(`/subjects/${s.id}`);
      setNote(`Subject ${s.code} deleted.`);
      list.reload();
    } catch (err) {
      setNote((err as Error).message);
    }
  };

  return (
    <section aria-labelledby="subjects-title">
      <h1 id="subjects-title">Subjects</h1>
      <div className="two-col">
        <div>
          <ErrorNote error={list.error} />
          {list.data && list.data.items.length === 0 && <p>No subjects yet.</p>}
          {list.data && list.data.items.length > 0 && (
            <div className="table-wrap">
              <table className="table">
                <caption className="sr-only">Subjects of your organization</caption>
                <thead>
                  <tr>
                    <th scope="col">Code</th>
                    <th scope="col">Height (m)</th>
                    <th scope="col">Mass (kg)</th>
                    <th scope="col">Sex</th>
                    <th scope="col">Born</th>
                    <th scope="col">
                      <span className="sr-only">Actions</span>
                    </th>
                  </tr>
                </thead>
                <tbody>
                  {list.data.items.map((s) => (
                    <tr key={s.id}>
                      <th scope="row">
                        <Link to={`/sessions?subject_id=${s.id}`}>{s.code}</Link>
                      </th>
                      <td>{fmtNumber(s.height_m, 2)}</td>
                      <td>{fmtNumber(s.mass_kg, 1)}</td>
                      <td>{s.sex ?? "–"}</td>
                      <td>{s.birth_year ?? "–"}</td>
                      <td className="actions">
                        <button
                          type="button"
                          className="btn btn-small"
                          aria-label={`Edit subject ${s.code}`}
                          onClick={() => {
                            setEditing(s);
                            setDraft(draftOf(s));
                            setErrors({});
                          }}
                        >
                          Edit
                        </button>
                        <button
                          type="button"
                          className="btn btn-small btn-danger"
                          aria-label={`Delete subject ${s.code}`}
                          onClick={() => remove(s)}
                        >
                          Delete
                        </button>
                      </td>
                    </tr>
                  ))}
                </tbody>
              </table>
            </div>
          )}
        </div>
        <form className="card" onSubmit={submit} aria-labelledby="subject-form-title" noValidate>
          <h2 id="subject-form-title">{editing ? `Edit subject ${editing.code}` : "Add a subject"}</h2>
          <Field label="Code (pseudonymous, no names)" name="subject_code" errors={errors.subject_code}>
            <input value={draft.code} onChange={set("code")} required maxLength={64} />
          </Field>
          <div className="row">
            <Field label="Height (m)" name="height" errors={errors.height}>
              <input type="number" inputMode="decimal" step="0.01" value={draft.height} onChange={set("height")} />
            </Field>
            <Field label="Mass (kg)" name="mass" errors={errors.mass}>
              <input type="number" inputMode="decimal" step="0.1" value={draft.mass} onChange={set("mass")} />
            </Field>
          </div>
          <div className="row">
            <SexField value={draft.sex} onChange={set("sex")} errors={errors.sex} />
            <Field label="Birth year" name="birth_year" errors={errors.birth_year}>
              <input type="number" inputMode="numeric" value={draft.birth_year} onChange={set("birth_year")} />
            </Field>
          </div>
          <Field label="Notes" name="subject_notes" errors={errors.subject_notes}>
            <textarea rows={2} value={draft.notes} onChange={set("notes")} />
          </Field>
          <FieldErrors errors={errors[FORM]} field={FORM} />
          <div className="buttons">
            <button className="btn btn-primary" type="submit">
              {editing ? "Save" : "Add subject"}
            </button>
            {editing && (
              <button
                className="btn"
                type="button"
                onClick={() => {
                  setEditing(null);
                  setDraft(EMPTY);
                  setErrors({});
                }}
              >
                Cancel
              </button>
            )}
          </div>
          <p role="status" className="status-note">
            {note}
          </p>
        </form>
      </div>
    </section>
  );
}

// Upload a session: a file (drag and drop or the file chooser; the server calibrates a raw
// device recording's .zip), the subject (existing or new, with height and mass) and the
// recording's metadata; the server's problems at their fields.
import { useRef, useState, type DragEvent, type FormEvent } from "react";
import { useNavigate } from "react-router";
import { ApiError, FORM, problemsByField, type UploadProgress } from "../api/client";
import type { Page, Subject, UploadOut } from "../api/types";
import { useAuth } from "../auth";
import { Field, FieldErrors } from "../components/Field";
import { SexField } from "../components/SexField";
import { useAsync } from "../hooks";
import { subjectFieldMap, uploadFieldMap } from "../lib/fields";
import { fmtBytes, localInputToIso } from "../lib/format";
import { subjectBody } from "./Subjects";

const NEW = "new";

export function UploadPage() {
  const { api } = useAuth();
  const navigate = useNavigate();
  const subjects = useAsync(() => api.get<Page<Subject>>("/subjects", { limit: 200 }), [api]);
  const [file, setFile] = useState<File | null>(null);
  const [dragging, setDragging] = useState(false);
  const [subject, setSubject] = useState("");
  const [code, setCode] = useState("");
  const [height, setHeight] = useState("");
  const [mass, setMass] = useState("");
  const [sex, setSex] = useState("");
  const [recordedAt, setRecordedAt] = useState("");
  const [notes, setNotes] = useState("");
  const [errors, setErrors] = useState<Record<string, string[]>>({});
  const [sent, setSent] = useState<UploadProgress | null>(null);
  const [busy, setBusy] = useState(false);
  const summary = useRef<HTMLDivElement>(null);

  const onDrop = (e: DragEvent) => {
    e.preventDefault();
    setDragging(false);
    const f = e.dataTransfer.files?.[0];
    if (f) {
      setFile(f);
      setErrors((x) => ({ ...x, file: [] }));
    }
  };

  const fail = (found: Record<string, string[]>) => {
    setErrors(found);
    requestAnimationFrame(() => summary.current?.focus());
  };

  const createSubject = async (): Promise<number | null> => {
    try {
      const s = await api.post<Subject>("/subjects", subjectBody({ code, height, mass, sex, birth_year: "", notes: "" }));
      setSubject(String(s.id)); // a retry uploads with it instead of adding it again
      subjects.reload();
      return s.id;
    } catch (err) {
      if (err instanceof ApiError && err.problems.length) fail(problemsByField(err.problems, subjectFieldMap));
      else if (err instanceof ApiError && err.status === 409)
        fail({ subject_code: [`${err.detail}; choose it in the subject list`] });
      else fail({ [FORM]: [(err as Error).message] });
      return null;
    }
  };

  const submit = async (e: FormEvent) => {
    e.preventDefault();
    if (!file) {
      fail({ file: ["choose a session file (.npz or .csv) or a raw device recording (.zip) first"] });
      return;
    }
    setBusy(true);
    setErrors({});
    try {
      let subjectId: number | null = subject && subject !== NEW ? Number(subject) : null;
      if (subject === NEW) {
        subjectId = await createSubject();
        if (subjectId === null) return;
      }
      const metadata: Record<string, unknown> = {};
      if (subjectId !== null) metadata.subject_id = subjectId;
      if (recordedAt) metadata.recorded_at = localInputToIso(recordedAt);
      if (notes) metadata.notes = notes;
      const form = new FormData();
      form.append("file", file, file.name);
      form.append("metadata", JSON.stringify(metadata));
      setSent({ loaded: 0, total: file.size });
      const { status, body } = await api.upload<UploadOut>("/sessions", form, setSent);
      const notice =
        status === 200 ? `This file was uploaded before (session ${body.session.id}); here is its latest run.` : null;
      if (body.run) navigate(`/runs/${body.run.id}`, { state: { notice } });
      else navigate("/sessions");
    } catch (err) {
      if (err instanceof ApiError && err.problems.length) fail(problemsByField(err.problems, uploadFieldMap));
      else fail({ [FORM]: [(err as Error).message] });
    } finally {
      setBusy(false);
      setSent(null);
    }
  };

  const count = Object.values(errors).reduce((n, l) => n + l.length, 0);
  return (
    <section aria-labelledby="upload-title">
      <h1 id="upload-title">Upload a session</h1>
      <form className="upload-form" onSubmit={submit} noValidate>
        <div ref={summary} tabIndex={-1} className="error-summary" aria-live="assertive">
          {count > 0 && (
            <p role="alert">
              The upload was not accepted: {count} problem{count > 1 ? "s" : ""}, shown at {count > 1 ? "their" : "its"}{" "}
              field{count > 1 ? "s" : ""}.
            </p>
          )}
        </div>
        <div className={`field dropzone-field${errors.file?.length ? " field-invalid" : ""}`} data-field="file">
          <label
            htmlFor="session-file"
            className={`dropzone${dragging ? " dropzone-active" : ""}`}
            data-testid="dropzone"
            onDragEnter={(e) => {
              e.preventDefault();
              setDragging(true);
            }}
            onDragOver={(e) => e.preventDefault()}
            onDragLeave={() => setDragging(false)}
            onDrop={onDrop}
          >
            <span className="dropzone-title">Session file</span>
            {file ? (
              <span className="dropzone-file">
                {file.name} · {fmtBytes(file.size)}
              </span>
            ) : (
              <span>Drop a .npz or .csv session file, or a raw device recording (.zip), here, or press Enter to choose one</span>
            )}
          </label>
          <input
            id="session-file"
            className="visually-hidden-input"
            type="file"
            name="file"
            accept=".npz,.csv,.zip"
            aria-invalid={errors.file?.length ? true : undefined}
            aria-describedby={errors.file?.length ? "file-errors" : undefined}
            onChange={(e) => {
              setFile(e.target.files?.[0] ?? null);
              setErrors((x) => ({ ...x, file: [] }));
            }}
          />
          <FieldErrors id="file-errors" errors={errors.file} field="file" />
        </div>

        <fieldset className="card">
          <legend>Subject</legend>
          <Field label="Subject" name="subject" errors={errors.subject}>
            <select value={subject} onChange={(e) => setSubject(e.target.value)}>
              <option value="">none (anonymous session)</option>
              {(subjects.data?.items ?? []).map((s) => (
                <option key={s.id} value={s.id}>
                  {s.code}
                  {s.height_m ? ` · ${s.height_m} m` : ""}
                  {s.mass_kg ? ` · ${s.mass_kg} kg` : ""}
                </option>
              ))}
              <option value={NEW}>new subject…</option>
            </select>
          </Field>
          {subject === NEW && (
            <div className="new-subject">
              <Field label="Subject code" name="subject_code" errors={errors.subject_code} hint="pseudonymous, no names">
                <input value={code} onChange={(e) => setCode(e.target.value)} maxLength={64} />
              </Field>
              <div className="row">
                <Field label="Height (m)" name="height" errors={errors.height}>
                  <input type="number" inputMode="decimal" step="0.01" value={height} onChange={(e) => setHeight(e.target.value)} />
                </Field>
                <Field label="Mass (kg)" name="mass" errors={errors.mass}>
                  <input type="number" inputMode="decimal" step="0.1" value={mass} onChange={(e) => setMass(e.target.value)} />
                </Field>
                <SexField value={sex} onChange={(e) => setSex(e.target.value)} errors={errors.sex} />
              </div>
            </div>
          )}
          <p className="hint">The processing uses the height and mass stored in the session file.</p>
        </fieldset>

        <fieldset className="card">
          <legend>Recording</legend>
          <Field label="Recorded at" name="recorded_at" errors={errors.recorded_at} hint="your local time">
            <input type="datetime-local" value={recordedAt} onChange={(e) => setRecordedAt(e.target.value)} />
          </Field>
          <Field label="Notes" name="notes" errors={errors.notes}>
            <textarea rows={3} value={notes} onChange={(e) => setNotes(e.target.value)} maxLength={10000} />
          </Field>
        </fieldset>

        <FieldErrors errors={errors[FORM]} field={FORM} />
        {sent && (
          <progress
            className="progress"
            max={sent.total || 1}
            value={sent.loaded}
            aria-label="Upload progress"
          />
        )}
        <button className="btn btn-primary" type="submit" disabled={busy}>
          {busy ? "Uploading…" : "Upload and process"}
        </button>
      </form>
    </section>
  );
}

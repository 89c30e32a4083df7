// A labelled form field with the server's problems shown under it.
import { useId, type ReactElement, cloneElement } from "react";

interface Props {
  label: string;
  errors?: string[];
  hint?: string;
  /** the input, select or textarea (its id and aria attributes are set here) */
  children: ReactElement<Record<string, unknown>>;
  name: string;
}

export function Field({ label, errors, hint, children, name }: Props) {
  const id = useId();
  const errId = `${id}-error`;
  const hintId = `${id}-hint`;
  const described = [hint ? hintId : null, errors?.length ? errId : null].filter(Boolean).join(" ");
  return (
    <div className={`field${errors?.length ? " field-invalid" : ""}`} data-field={name}>
      <label htmlFor={id}>{label}</label>
      {cloneElement(children, {
        id,
        name,
        "aria-invalid": errors?.length ? true : undefined,
        "aria-describedby": described || undefined,
      })}
      {hint && (
        <small id={hintId} className="hint">
          {hint}
        </small>
      )}
      <FieldErrors id={errId} errors={errors} field={name} />
    </div>
  );
}

export function FieldErrors({ id, errors, field }: { id?: string; errors?: string[]; field: string }) {
  if (!errors?.length) return null;
  return (
    <ul id={id} className="field-errors" data-error-for={field} role="alert">
      {errors.map((e, i) => (
        <li key={i}>{e}</li>
      ))}
    </ul>
  );
}

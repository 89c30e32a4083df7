// Which form field each server problem belongs to (upload and subject forms).
import type { FieldMap } from "../api/client";

const UPLOAD_METADATA: Record<string, string> = {
  subject_id: "subject",
  subject_code: "subject",
  recorded_at: "recorded_at",
  notes: "notes",
};

/** Problems of POST /sessions: `metadata.<key>` at its form field, anything else (`file`,
 * the session's arrays such as `imu_acc`, its `meta.subject.*`) at the file. */
export const uploadFieldMap: FieldMap = (serverField) => {
  if (serverField === "metadata") return null;
  if (serverField.startsWith("metadata.")) {
    const key = serverField.slice("metadata.".length).split(".")[0];
    const field = UPLOAD_METADATA[key];
    return field ? { field } : null;
  }
  if (serverField === "file") return { field: "file" };
  return { field: "file", qualify: true };
};

const SUBJECT_FIELDS: Record<string, string> = {
  code: "subject_code",
  height_m: "height",
  mass_kg: "mass",
  sex: "sex",
  birth_year: "birth_year",
  notes: "subject_notes",
};

/** Problems of POST/PATCH /subjects, by the subject form's fields. */
export const subjectFieldMap: FieldMap = (serverField) => {
  const field = SUBJECT_FIELDS[serverField.split(".")[0]];
  return field ? { field } : null;
};

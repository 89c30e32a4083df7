// The subject's sex as the API takes it ("" when not given), for the subject and upload forms.
import type { ChangeEvent } from "react";
import { Field } from "./Field";

interface Props {
  value: string;
  onChange: (e: ChangeEvent<HTMLSelectElement>) => void;
  errors?: string[];
}

export function SexField({ value, onChange, errors }: Props) {
  return (
    <Field label="Sex" name="sex" errors={errors}>
      <select value={value} onChange={onChange}>
        <option value="">not given</option>
        <option value="female">female</option>
        <option value="male">male</option>
        <option value="other">other</option>
      </select>
    </Field>
  );
}

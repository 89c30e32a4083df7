// Display formatting.

export function fmtNumber(v: number | null | undefined, digits = 2): string {
  return v === null || v === undefined || !Number.isFinite(v) ? "–" : v.toFixed(digits);
}

export function fmtMeanSd(mean: number | null | undefined, sd: number | null | undefined, digits = 2): string {
  if (mean === null || mean === undefined || !Number.isFinite(mean)) return "–";
  return sd === null || sd === undefined || !Number.isFinite(sd)
    ? mean.toFixed(digits)
    : `${mean.toFixed(digits)} ± ${sd.toFixed(digits)}`;
}

export function fmtBytes(n: number): string {
  if (n < 1024) return `${n} B`;
  if (n < 1024 ** 2) return `${(n / 1024).toFixed(1)} KiB`;
  return `${(n / 1024 ** 2).toFixed(1)} MiB`;
}

export function fmtDate(iso: string | null | undefined): string {
  if (!iso) return "–";
  const d = new Date(iso);
  return Number.isNaN(d.getTime())
    ? iso
    : d.toLocaleString(undefined, { dateStyle: "medium", timeStyle: "short" });
}

export function fmtDuration(s: number): string {
  if (!Number.isFinite(s)) return "–";
  const m = Math.floor(s / 60);
  const rest = Math.round(s - m * 60);
  return m ? `${m} min ${rest} s` : `${s.toFixed(1)} s`;
}

/** A datetime-local input's value ("2026-03-01T09:30") as ISO 8601 with the browser's
 * timezone offset, as the API asks for; "" stays "". */
export function localInputToIso(value: string): string {
  if (!value) return "";
  const d = new Date(value);
  if (Number.isNaN(d.getTime())) return value; // let the server name the problem
  const off = -d.getTimezoneOffset();
  const sign = off >= 0 ? "+" : "-";
  const pad = (n: number) => String(Math.floor(Math.abs(n))).padStart(2, "0");
  const seconds = value.length > 16 ? "" : ":00";
  return `${value}${seconds}${sign}${pad(off / 60)}:${pad(off % 60)}`;
}

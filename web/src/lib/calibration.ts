// The calibration quality of a session made from raw device recordings
// (services/sensors/devices: meta.devices[name].calibration) as table rows.

export type DeviceKind = "imu" | "insole";

export interface CalibrationRow {
  device: string; // the session's device name (left_wrist … right)
  label: string;
  kind: DeviceKind;
  gravityAxisDeg: number | null;
  headingSpreadDeg: number | null;
  bodyWeightRatio: number | null;
  quietStanceShare: number | null;
  clockOffsetMs: number | null;
  clockDriftPpm: number | null;
  clockMethod: string;
  clockEvents: number | null; // an insole aligned by its own events: how many were paired
  clockSpreadMs: number | null; // and how far their lags spread
  warnings: string[];
}

/** Device names in the session's order (DESIGN §2) and how the dashboard names them. */
export const DEVICES: [string, string, DeviceKind][] = [
  ["left_wrist", "Left wrist", "imu"],
  ["right_wrist", "Right wrist", "imu"],
  ["left_foot", "Left foot", "imu"],
  ["right_foot", "Right foot", "imu"],
  ["left", "Left insole", "insole"],
  ["right", "Right insole", "insole"],
];

const num = (v: unknown): number | null => (typeof v === "number" && Number.isFinite(v) ? v : null);

/** One row per device that carries a calibration; none for a session uploaded as format v1. */
export function calibrationRows(meta: Record<string, unknown> | null | undefined): CalibrationRow[] {
  const devices = meta?.devices;
  if (!devices || typeof devices !== "object") return [];
  const rows: CalibrationRow[] = [];
  for (const [device, label, kind] of DEVICES) {
    const entry = (devices as Record<string, unknown>)[device];
    const cal = entry && typeof entry === "object" ? (entry as Record<string, unknown>).calibration : undefined;
    if (!cal || typeof cal !== "object") continue;
    const c = cal as Record<string, unknown>;
    const offset = num(c.clock_offset_s);
    rows.push({
      device,
      label,
      kind,
      gravityAxisDeg: num(c.gravity_axis_deg),
      headingSpreadDeg: num(c.heading_spread_deg),
      bodyWeightRatio: num(c.body_weight_ratio_single_support),
      quietStanceShare: num(c.quiet_stance_share),
      clockOffsetMs: offset === null ? null : offset * 1000,
      clockDriftPpm: num(c.clock_drift_ppm),
      clockMethod: typeof c.clock_method === "string" ? c.clock_method : "",
      clockEvents: num(c.clock_events),
      clockSpreadMs: num(c.clock_spread_ms),
      warnings: Array.isArray(c.warnings) ? c.warnings.filter((w): w is string => typeof w === "string") : [],
    });
  }
  return rows;
}

/** How many of the rows carry warnings. */
export function flagged(rows: CalibrationRow[]): number {
  return rows.filter((r) => r.warnings.length > 0).length;
}

// The gait metrics (services/analysis/gait.py) as table rows and plot curves.
import type { CycleCurve, GaitMetrics, SideCurves } from "../api/types";

export interface MetricRow {
  key: string;
  label: string;
  unit: string;
  digits: number;
}

/** Spatio-temporal parameters in the order clinicians read them. */
export const SPATIOTEMPORAL: MetricRow[] = [
  { key: "speed_mps", label: "Walking speed", unit: "m/s", digits: 2 },
  { key: "cadence_spm", label: "Cadence", unit: "steps/min", digits: 1 },
  { key: "stride_time_s", label: "Stride time", unit: "s", digits: 2 },
  { key: "step_time_s", label: "Step time", unit: "s", digits: 2 },
  { key: "stride_length_m", label: "Stride length", unit: "m", digits: 2 },
  { key: "step_length_m", label: "Step length", unit: "m", digits: 2 },
  { key: "step_width_m", label: "Step width", unit: "m", digits: 2 },
  { key: "stance_pct", label: "Stance", unit: "% cycle", digits: 1 },
  { key: "swing_pct", label: "Swing", unit: "% cycle", digits: 1 },
  { key: "double_support_pct", label: "Double support", unit: "% cycle", digits: 1 },
  { key: "single_support_pct", label: "Single support", unit: "% cycle", digits: 1 },
];

export interface SideValue {
  mean: number | null;
  sd: number | null;
}

export interface TableRow extends MetricRow {
  left: SideValue;
  right: SideValue;
  both: number | null;
  symmetry: number | null;
}

const num = (v: unknown): number | null => (typeof v === "number" && Number.isFinite(v) ? v : null);

/** One row per spatio-temporal parameter: left and right (mean, SD), both sides, and the
 * symmetry index (%) where the analysis gives one. */
export function spatiotemporalRows(g: GaitMetrics): TableRow[] {
  return SPATIOTEMPORAL.map((row) => ({
    ...row,
    left: { mean: num(g.left[row.key]), sd: num(g.left.sd?.[row.key]) },
    right: { mean: num(g.right[row.key]), sd: num(g.right.sd?.[row.key]) },
    both: num(g[row.key]),
    symmetry: num(g.symmetry_index_pct?.[row.key]),
  }));
}

export interface CurveSpec {
  group: "curves" | "moments";
  joint: string;
  component: string;
  title: string;
  unit: string;
}

/** The report's cycle curves: sagittal angles of pelvis, hip, knee and ankle, then moments. */
export const REPORT_CURVES: CurveSpec[] = [
  { group: "curves", joint: "pelvis", component: "tilt", title: "Pelvic tilt", unit: "deg" },
  { group: "curves", joint: "hip", component: "flexion", title: "Hip flexion", unit: "deg" },
  { group: "curves", joint: "hip", component: "adduction", title: "Hip adduction", unit: "deg" },
  { group: "curves", joint: "knee", component: "flexion", title: "Knee flexion", unit: "deg" },
  { group: "curves", joint: "ankle", component: "dorsiflexion", title: "Ankle dorsiflexion", unit: "deg" },
  { group: "moments", joint: "hip", component: "extension", title: "Hip extensor moment", unit: "N·m/kg" },
  { group: "moments", joint: "knee", component: "extension", title: "Knee extensor moment", unit: "N·m/kg" },
  { group: "moments", joint: "ankle", component: "plantarflexion", title: "Ankle plantarflexor moment", unit: "N·m/kg" },
];

export function curveOf(g: GaitMetrics, spec: CurveSpec): SideCurves | null {
  const group = spec.group === "curves" ? g.curves : g.moments;
  return group?.[spec.joint]?.[spec.component] ?? null;
}

/** Mean, mean − SD and mean + SD of a cycle curve (nulls where it has no strides). */
export function bandOf(c: CycleCurve, samples: number): [(number | null)[], (number | null)[], (number | null)[]] {
  const mean = c.mean ?? new Array<number | null>(samples).fill(null);
  const sd = c.sd ?? new Array<number | null>(samples).fill(null);
  const lo = mean.map((m, i) => (m === null ? null : m - (sd[i] ?? 0)));
  const hi = mean.map((m, i) => (m === null ? null : m + (sd[i] ?? 0)));
  return [mean, lo, hi];
}

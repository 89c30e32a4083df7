// Bodies of the GRIP API (/api/v1), as api/schemas.py and api/routers/series.py define them.

export interface Problem {
  field: string;
  problem: string;
}

export interface Page<T> {
  items: T[];
  total: number;
  limit: number;
  offset: number;
}

export interface Subject {
  id: number;
  code: string;
  height_m: number | null;
  mass_kg: number | null;
  sex: string | null;
  birth_year: number | null;
  notes: string;
  created_at: string;
  updated_at: string;
}

export type RunStatus = "queued" | "running" | "succeeded" | "failed" | "cancelled";
export const TERMINAL: readonly RunStatus[] = ["succeeded", "failed", "cancelled"];

export interface Run {
  id: number;
  session_id: number;
  status: RunStatus;
  stage: string | null;
  progress: number;
  model_version: string;
  timings: Record<string, number>;
  error: string | null;
  worker_host: string | null;
  attempt: number;
  fps: number | null;
  num_frames: number | null;
  created_at: string;
  started_at: string | null;
  finished_at: string | null;
  deadline_at: string;
  links: Record<string, string>;
}

export interface SessionRecord {
  id: number;
  subject_id: number | null;
  recorded_at: string | null;
  uploaded_at: string;
  sha256: string;
  format: string;
  filename: string;
  size_bytes: number;
  duration_s: number;
  sample_rate_hz: number;
  meta: {
    subject?: { height_m?: number; mass_kg?: number; sex?: string; age?: number };
    notes?: string;
    [key: string]: unknown;
  };
  notes: string;
}

export interface UploadOut {
  session: SessionRecord;
  run: Run | null;
  created: boolean;
}

export interface Artifact {
  id: number;
  name: string;
  kind: string;
  size_bytes: number;
  content_type: string;
  created_at: string;
  url: string;
}

export interface SignedIn {
  id: number;
  key: string;
  kind: string;
  expires_at: string | null;
}

export interface User {
  id: number;
  email: string;
  role: string;
  created_at: string;
}

export interface FramesOut {
  run_id: number;
  fps: number | null;
  num_frames: number;
  start: number;
  stop: number;
  fields: Record<string, unknown>;
}

/** Mean ± SD over strides at 101 samples of the gait cycle (services/analysis/gait.py). */
export interface CycleCurve {
  n: number;
  mean: (number | null)[] | null;
  sd: (number | null)[] | null;
}
export type SideCurves = Record<"left" | "right", CycleCurve>;

export interface SideSummary {
  n_strides: number;
  sd: Record<string, number | null>;
  [key: string]: number | null | Record<string, number | null>;
}

export interface GaitMetrics {
  subject: { height_m: number | null; mass_kg: number | null };
  fps: number;
  duration_s: number;
  n_strides: Record<"left" | "right", number>;
  left: SideSummary;
  right: SideSummary;
  symmetry_index_pct: Record<string, number | null>;
  cycle_samples: number;
  curves: Record<string, Record<string, SideCurves>>;
  moments: Record<string, Record<string, SideCurves>> | null;
  grf_pct_bw: SideCurves | null;
  conventions: Record<string, string>;
  notes: string[];
  [key: string]: unknown;
}

export interface MetricsOut {
  run_id: number;
  model_version: string;
  metrics: { gait?: GaitMetrics; [key: string]: unknown };
  timings: Record<string, number>;
}

export type Sides = Record<"left" | "right", (number | null)[]>;

export interface SeriesOut {
  run_id: number;
  fps: number;
  num_frames: number;
  time_s: (number | null)[];
  angles_deg: Record<"hip" | "knee" | "ankle", Sides>;
  vgrf_n: { insole: Sides | null; simulated: Sides | null };
  body_weight_n: number | null;
  moments_nm_per_kg: Record<"hip" | "knee" | "ankle", Sides> | null;
  recovered: number[];
  conventions: Record<string, string>;
}

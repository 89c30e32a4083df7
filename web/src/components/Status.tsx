// Status chips and progress bars of runs.
import type { Run } from "../api/types";
import { percent } from "../lib/progress";

const LABELS: Record<string, string> = {
  queued: "Queued",
  running: "Processing",
  succeeded: "Done",
  failed: "Failed",
  cancelled: "Cancelled",
};

export function StatusChip({ run }: { run: Run | null }) {
  if (!run) return <span className="chip chip-none">No run</span>;
  return (
    <span className={`chip chip-${run.status}`} data-status={run.status} title={run.error ?? undefined}>
      {LABELS[run.status] ?? run.status}
    </span>
  );
}

/** What each pipeline stage (services/pipeline.py) does, for people. */
const STAGES: Record<string, string> = {
  validate: "checking the session file",
  kinematics: "estimating the pose (KinematicsNet)",
  dynamics: "simulating the physics (DynamicsNet)",
  analysis: "gait analysis",
  render: "rendering the preview video",
  done: "finishing",
};

export function stageLabel(run: Run): string {
  if (run.status === "queued") return "waiting for a worker";
  if (run.status === "succeeded") return "done";
  if (run.status === "failed") return run.error ?? "failed";
  if (run.status === "cancelled") return "cancelled";
  if (!run.stage) return "starting";
  return STAGES[run.stage] ?? `stage: ${run.stage}`;
}

export function RunProgress({ run, label }: { run: Run; label: string }) {
  const pct = percent(run);
  return (
    <div className="progress-wrap">
      <progress
        className="progress"
        max={100}
        value={pct}
        aria-label={label}
        aria-valuetext={`${pct.toFixed(0)} % — ${stageLabel(run)}`}
      />
      <span className="progress-text" aria-hidden="true">
        {pct.toFixed(0)} % · {stageLabel(run)}
      </span>
    </div>
  );
}

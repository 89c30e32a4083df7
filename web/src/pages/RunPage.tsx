// One run: status and live progress; once done, the preview video, the 3D viewer and the plots
// on one time cursor, the gait metrics and the downloads.
import { useMemo, useState, type KeyboardEvent } from "react";
import { Link, useLocation, useParams } from "react-router";
import type { Api } from "../api/client";
import type { FramesOut, MetricsOut, Run, SeriesOut, SessionRecord, Subject } from "../api/types";
import { TERMINAL } from "../api/types";
import { useAuth } from "../auth";
import { SIDE_COLORS, TimePlot, type SeriesSpec } from "../components/Charts";
import { CalibrationQuality } from "../components/CalibrationQuality";
import { ErrorNote } from "../components/Layout";
import { PlaybackBar, handlePlaybackKey, usePlaybackClock } from "../components/Playback";
import { Downloads, MetricsTable, PREVIEW, PreviewVideo, useArtifacts } from "../components/RunParts";
import { RunProgress, StatusChip } from "../components/Status";
import { Viewer3D } from "../components/Viewer3D";
import { useAsync, useLiveRun } from "../hooks";
import { calibrationRows, flagged } from "../lib/calibration";
import { fmtDate, fmtDuration, fmtNumber } from "../lib/format";
import { motionFromFrames, type Motion } from "../lib/skeleton";
import { Timeline } from "../lib/timeline";

const FRAMES_PER_PAGE = 3600;

async function loadMotion(api: Api, runId: number, total: number, onPage: (done: number) => void): Promise<Motion> {
  const pages: FramesOut[] = [];
  for (let start = 0; start < total; start += FRAMES_PER_PAGE) {
    pages.push(await api.get<FramesOut>(`/runs/${runId}/frames`, { start, stop: Math.min(total, start + FRAMES_PER_PAGE) }));
    onPage(Math.min(total, start + FRAMES_PER_PAGE));
  }
  return motionFromFrames(pages);
}

export function RunPage() {
  const { runId } = useParams();
  return <RunView key={runId} runId={Number(runId)} />;
}

function RunView({ runId }: { runId: number }) {
  const { api } = useAuth();
  const location = useLocation();
  const notice = (location.state as { notice?: string | null } | null)?.notice;
  const first = useAsync(() => api.get<Run>(`/runs/${runId}`), [api, runId]);
  const run = useLiveRun(first.data ?? null);
  const session = useAsync(
    () => (run ? api.get<SessionRecord>(`/sessions/${run.session_id}`) : Promise.resolve(undefined)),
    [api, run?.session_id],
  );
  const subjectId = session.data?.subject_id;
  const subject = useAsync(
    () => (subjectId ? api.get<Subject>(`/subjects/${subjectId}`) : Promise.resolve(undefined)),
    [api, subjectId],
  );
  const [cancelError, setCancelError] = useState<Error | undefined>();

  if (Number.isNaN(runId)) return <p role="alert">No such run.</p>;
  if (first.error) return <ErrorNote error={first.error} />;
  if (!run)
    return (
      <p className="loading" role="status">
        Loading run {runId}…
      </p>
    );
  const active = !TERMINAL.includes(run.status);
  const toCheck = flagged(calibrationRows(session.data?.meta));
  return (
    <article className="run-page" aria-labelledby="run-title">
      <div className="page-head">
        <div>
          <h1 id="run-title">
            {session.data?.filename ?? `Session ${run.session_id}`} <StatusChip run={run} />
          </h1>
          <p className="subtitle">
            Run {run.id} · subject {subject.data?.code ?? "–"} · recorded {fmtDate(session.data?.recorded_at)} ·{" "}
            {session.data ? fmtDuration(session.data.duration_s) : ""} · model {run.model_version}
          </p>
        </div>
        <div className="buttons no-print">
          {run.status === "succeeded" && (
            <Link className="btn" to={`/runs/${run.id}/report`}>
              Gait report
            </Link>
          )}
          {active && (
            <button
              type="button"
              className="btn btn-danger"
              onClick={() => api.post(`/runs/${run.id}/cancel`).catch((e: Error) => setCancelError(e))}
            >
              Cancel run
            </button>
          )}
        </div>
      </div>
      {notice && (
        <p className="notice" role="status">
          {notice}
        </p>
      )}
      {toCheck > 0 && (
        <p className="notice calibration-warn" data-testid="calibration-notice">
          The calibration flags {toCheck} device{toCheck > 1 ? "s" : ""}:{" "}
          <a href="#calibration-title">see the calibration quality</a>.
        </p>
      )}
      <ErrorNote error={cancelError} />
      {active && (
        <section className="card" aria-label="Progress" data-testid="run-progress">
          <RunProgress run={run} label="Processing progress" />
        </section>
      )}
      {run.status === "failed" && (
        <p className="error-note" role="alert">
          Processing failed: {run.error}
        </p>
      )}
      {run.status === "cancelled" && <p className="notice">This run was cancelled.</p>}
      {run.status === "succeeded" && <Results run={run} />}
      <CalibrationQuality session={session.data} />
    </article>
  );
}

function Results({ run }: { run: Run }) {
  const { api } = useAuth();
  const [loaded, setLoaded] = useState(0);
  const total = run.num_frames ?? 0;
  const motion = useAsync(() => loadMotion(api, run.id, total, setLoaded), [api, run.id, total]);
  const series = useAsync(() => api.get<SeriesOut>(`/runs/${run.id}/series`), [api, run.id]);
  const metrics = useAsync(() => api.get<MetricsOut>(`/runs/${run.id}/metrics`), [api, run.id]);
  const artifacts = useArtifacts(run.id, true);
  const timeline = useMemo(
    () => (total > 0 ? new Timeline(total, run.fps ?? 60) : null),
    [total, run.fps],
  );
  const gait = metrics.data?.metrics.gait;

  const onKey = (e: KeyboardEvent) => {
    const tag = (e.target as HTMLElement).tagName;
    if (!timeline || ["INPUT", "SELECT", "TEXTAREA", "BUTTON", "VIDEO", "A"].includes(tag)) return;
    if (handlePlaybackKey(timeline, e)) e.preventDefault();
  };

  return (
    <>
      <div className="media-grid">
        <section className="card" aria-labelledby="video-title">
          <h2 id="video-title">Preview video</h2>
          <PreviewVideo
            artifact={artifacts.items.find((a) => a.name === PREVIEW)}
            waiting={artifacts.waiting}
            timeline={timeline}
          />
        </section>
        <section
          className="card motion"
          aria-labelledby="viewer-title"
          aria-describedby="viewer-keys"
          tabIndex={0}
          onKeyDown={onKey}
        >
          <h2 id="viewer-title">Reconstructed motion</h2>
          <p id="viewer-keys" className="sr-only">
            Space plays or pauses; the arrow keys step one frame, with Shift one second; Home and End jump to the ends.
          </p>
          {motion.error && <ErrorNote error={motion.error} />}
          {!motion.data && !motion.error && (
            <p className="loading" role="status">
              Loading frames {loaded} / {total}…
            </p>
          )}
          {motion.data && timeline && (
            <>
              <Viewer3D motion={motion.data} timeline={timeline} bodyWeight={series.data?.body_weight_n ?? null} />
              <PlaybackBar timeline={timeline} />
              <Clock timeline={timeline} />
            </>
          )}
        </section>
      </div>
      <section className="card" aria-labelledby="plots-title" onKeyDown={onKey}>
        <h2 id="plots-title">Joint angles, ground reaction force and joint moments</h2>
        <ErrorNote error={series.error} />
        {series.data && timeline && <Plots series={series.data} timeline={timeline} runId={run.id} />}
      </section>
      <section className="card" aria-labelledby="metrics-title">
        <h2 id="metrics-title">Gait metrics</h2>
        <ErrorNote error={metrics.error} />
        {gait ? <MetricsTable gait={gait} /> : metrics.data && <p>No gait analysis for this run.</p>}
        {gait && (
          <p>
            Walking speed {fmtNumber(gait.speed_mps as number | null)} m/s · cadence{" "}
            {fmtNumber(gait.cadence_spm as number | null, 1)} steps/min ·{" "}
            <Link to={`/runs/${run.id}/report`}>printable gait report</Link>
          </p>
        )}
      </section>
      <section className="card" aria-labelledby="downloads-title">
        <h2 id="downloads-title">Downloads</h2>
        <Downloads runId={run.id} sessionId={run.session_id} artifacts={artifacts.items} />
      </section>
    </>
  );
}

function Clock({ timeline }: { timeline: Timeline }) {
  usePlaybackClock(timeline);
  return null;
}

function Plots({ series, timeline, runId }: { series: SeriesOut; timeline: Timeline; runId: number }) {
  const time = useMemo(() => series.time_s.map((t) => t ?? 0), [series]);
  const sync = `run-${runId}`;
  const sides = (values: SeriesOut["angles_deg"]["hip"], prefix = ""): SeriesSpec[] => [
    { label: `${prefix}left`, values: values.left, color: SIDE_COLORS.left },
    { label: `${prefix}right`, values: values.right, color: SIDE_COLORS.right },
  ];
  const grf = useMemo(() => {
    const out: SeriesSpec[] = [];
    const { insole, simulated } = series.vgrf_n;
    if (insole) out.push(...sides(insole, "insole "));
    if (simulated)
      out.push(
        { label: "simulated left", values: simulated.left, color: "#0b3d7a", dash: [6, 4] },
        { label: "simulated right", values: simulated.right, color: "#8a3d00", dash: [6, 4] },
      );
    return out;
  }, [series]);
  const moments = useMemo(() => {
    const m = series.moments_nm_per_kg;
    if (!m) return null;
    const shade = { hip: ["#1f6fd1", "#e0731b"], knee: ["#0b3d7a", "#8a3d00"], ankle: ["#6aa6ee", "#f3ae74"] } as const;
    return (["hip", "knee", "ankle"] as const).flatMap((j) => [
      { label: `${j} left`, values: m[j].left, color: shade[j][0] },
      { label: `${j} right`, values: m[j].right, color: shade[j][1], dash: [5, 3] },
    ]);
  }, [series]);
  const angles = useMemo(
    () => ({
      hip: sides(series.angles_deg.hip),
      knee: sides(series.angles_deg.knee),
      ankle: sides(series.angles_deg.ankle),
    }),
    [series],
  );
  return (
    <div className="plots" data-testid="plots">
      <TimePlot title="Hip flexion (+) / extension" unit="deg" time={time} series={angles.hip} timeline={timeline} syncKey={sync} testId="plot-hip" />
      <TimePlot title="Knee flexion (+) / extension" unit="deg" time={time} series={angles.knee} timeline={timeline} syncKey={sync} testId="plot-knee" />
      <TimePlot title="Ankle dorsiflexion (+) / plantarflexion" unit="deg" time={time} series={angles.ankle} timeline={timeline} syncKey={sync} testId="plot-ankle" />
      <TimePlot title="Vertical GRF: insole vs simulated" unit="N" time={time} series={grf} timeline={timeline} syncKey={sync} testId="plot-grf" />
      {moments ? (
        <TimePlot title="Joint moments (sagittal, extensor / plantarflexor +)" unit="N·m/kg" time={time} series={moments} timeline={timeline} syncKey={sync} testId="plot-moments" />
      ) : (
        <p>No simulated joint torques in this run.</p>
      )}
    </div>
  );
}

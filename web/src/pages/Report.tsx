// The printable one-page gait report of a run: subject, session, spatio-temporal table and the
// gait cycle curves with left and right sides.
import { useEffect } from "react";
import { Link, useParams } from "react-router";
import type { MetricsOut, Run, SessionRecord, Subject } from "../api/types";
import { useAuth } from "../auth";
import { CyclePlot, SIDE_COLORS } from "../components/Charts";
import { ErrorNote } from "../components/Layout";
import { MetricsTable } from "../components/RunParts";
import { useAsync } from "../hooks";
import { fmtDate, fmtDuration, fmtNumber } from "../lib/format";
import { REPORT_CURVES, curveOf } from "../lib/gait";

const PLOT_WIDTH = 232;
const PLOT_HEIGHT = 118;

export function ReportPage() {
  const { runId } = useParams();
  const { api } = useAuth();
  const id = Number(runId);
  const data = useAsync(async () => {
    const run = await api.get<Run>(`/runs/${id}`);
    const [session, metrics] = await Promise.all([
      api.get<SessionRecord>(`/sessions/${run.session_id}`),
      api.get<MetricsOut>(`/runs/${id}/metrics`),
    ]);
    const subject = session.subject_id ? await api.get<Subject>(`/subjects/${session.subject_id}`) : null;
    return { run, session, metrics, subject };
  }, [api, id]);

  useEffect(() => {
    if (data.data) document.title = `Gait report · run ${id}`;
    return () => {
      document.title = "GRIP dashboard";
    };
  }, [data.data, id]);

  if (data.error)
    return (
      <main id="main" className="report">
        <ErrorNote error={data.error} />
        <Link to={`/runs/${id}`}>Back to the run</Link>
      </main>
    );
  if (!data.data)
    return (
      <main id="main" className="report">
        <p role="status">Loading the report…</p>
      </main>
    );
  const { run, session, metrics, subject } = data.data;
  const gait = metrics.metrics.gait;
  const person = session.meta.subject ?? {};
  return (
    <main id="main" className="report" data-testid="report">
      <div className="report-toolbar no-print">
        <Link to={`/runs/${id}`}>← Back to the run</Link>
        <button type="button" className="btn btn-primary" onClick={() => window.print()}>
          Print
        </button>
      </div>
      <header className="report-head">
        <h1>Gait report</h1>
        <dl className="facts">
          <div>
            <dt>Subject</dt>
            <dd>{subject?.code ?? "anonymous"}</dd>
          </div>
          <div>
            <dt>Height / mass</dt>
            <dd>
              {fmtNumber(subject?.height_m ?? person.height_m ?? null, 2)} m / {fmtNumber(subject?.mass_kg ?? person.mass_kg ?? null, 1)} kg
            </dd>
          </div>
          {(subject?.sex || subject?.birth_year) && (
            <div>
              <dt>Sex / born</dt>
              <dd>
                {subject?.sex ?? "–"} / {subject?.birth_year ?? "–"}
              </dd>
            </div>
          )}
          <div>
            <dt>Recorded</dt>
            <dd>{fmtDate(session.recorded_at)}</dd>
          </div>
          <div>
            <dt>Session</dt>
            <dd>
              {session.filename} · {fmtDuration(session.duration_s)} · {fmtNumber(session.sample_rate_hz, 0)} Hz
            </dd>
          </div>
          <div>
            <dt>Processed</dt>
            <dd>
              run {run.id}, {fmtDate(run.finished_at)} · {run.model_version}
            </dd>
          </div>
        </dl>
        {session.notes && <p className="report-notes">Notes: {session.notes}</p>}
      </header>
      {!gait ? (
        <p role="alert">This run has no gait analysis{run.status !== "succeeded" ? ` (it is ${run.status})` : ""}.</p>
      ) : (
        <>
          <section aria-label="Spatio-temporal parameters">
            <MetricsTable gait={gait} />
          </section>
          <section aria-labelledby="curves-title">
            <h2 id="curves-title">
              Gait cycle curves{" "}
              <span className="legend-inline">
                <span className="swatch" style={{ background: SIDE_COLORS.left }} /> left{" "}
                <span className="swatch" style={{ background: SIDE_COLORS.right }} /> right · mean ± 1 SD
              </span>
            </h2>
            <div className="cycle-grid">
              {REPORT_CURVES.map((spec) => {
                const c = curveOf(gait, spec);
                return c ? (
                  <CyclePlot
                    key={spec.title}
                    title={spec.title}
                    unit={spec.unit}
                    curves={c}
                    samples={gait.cycle_samples}
                    width={PLOT_WIDTH}
                    height={PLOT_HEIGHT}
                  />
                ) : null;
              })}
              {gait.grf_pct_bw && (
                <CyclePlot
                  title="Vertical GRF (simulated)"
                  unit="% BW"
                  curves={gait.grf_pct_bw}
                  samples={gait.cycle_samples}
                  width={PLOT_WIDTH}
                  height={PLOT_HEIGHT}
                />
              )}
            </div>
          </section>
          <footer className="report-foot">
            <p>
              Angles — hip: {gait.conventions.hip}; knee: {gait.conventions.knee}; ankle: {gait.conventions.ankle};
              pelvis: {gait.conventions.pelvis}. Moments: {gait.conventions.moments}. Cycle curves from the simulated
              foot contacts; strides that are not steady forward walking are left out.
            </p>
          </footer>
        </>
      )}
    </main>
  );
}

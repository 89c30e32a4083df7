// Pieces of the run page: preview video, gait metrics table, downloads.
import { useEffect, useRef, useState, useSyncExternalStore } from "react";
import { API_BASE } from "../api/client";
import type { Artifact, GaitMetrics } from "../api/types";
import { useAuth } from "../auth";
import { fmtBytes, fmtMeanSd, fmtNumber } from "../lib/format";
import { spatiotemporalRows } from "../lib/gait";
import type { Timeline } from "../lib/timeline";

export const PREVIEW = "preview.mp4";
const ARTIFACT_POLL_MS = 3000;
// a run succeeds once its video is rendered; a run without one (made before the render stage,
// or whose video is still being stored) is looked at a little longer
const RENDER_WAIT_MS = 60 * 1000;

/** The run's artifacts, polled until the preview video is among them (or a while passed). */
export function useArtifacts(runId: number, succeeded: boolean): { items: Artifact[]; waiting: boolean } {
  const { api } = useAuth();
  const [items, setItems] = useState<Artifact[]>([]);
  const [gaveUp, setGaveUp] = useState(false);
  const hasPreview = items.some((a) => a.name === PREVIEW);
  useEffect(() => {
    if (!succeeded || hasPreview) return;
    let live = true;
    const started = Date.now();
    const load = () =>
      api.get<Artifact[]>(`/runs/${runId}/artifacts`).then(
        (a) => live && setItems(a),
        () => {},
      );
    load();
    const timer = setInterval(() => {
      if (Date.now() - started > RENDER_WAIT_MS) {
        setGaveUp(true);
        clearInterval(timer);
        return;
      }
      load();
    }, ARTIFACT_POLL_MS);
    return () => {
      live = false;
      clearInterval(timer);
    };
  }, [api, runId, succeeded, hasPreview]);
  return { items, waiting: succeeded && !hasPreview && !gaveUp };
}

/** The preview video once rendered; it follows the time cursor when the cursor is moved. */
export function PreviewVideo({ artifact, waiting, timeline }: { artifact: Artifact | undefined; waiting: boolean; timeline: Timeline | null }) {
  const video = useRef<HTMLVideoElement>(null);
  const state = useSyncExternalStore(
    timeline?.subscribe ?? (() => () => {}),
    timeline?.getState ?? (() => null),
  );
  useEffect(() => {
    const v = video.current;
    if (!v || !state || state.playing || !v.paused) return;
    if (v.duration && state.time <= v.duration && Math.abs(v.currentTime - state.time) > 0.05) v.currentTime = state.time;
  }, [state]);
  if (!artifact)
    return (
      <div className="video-placeholder" role="status" data-testid="video-placeholder">
        {waiting ? (
          <>
            <span className="spinner" aria-hidden="true" /> Rendering the preview video…
          </>
        ) : (
          "No preview video for this run."
        )}
      </div>
    );
  return (
    <video
      ref={video}
      className="preview-video"
      data-testid="preview-video"
      src={artifact.url}
      controls
      muted
      playsInline
      preload="auto"
      aria-label="Preview video of the simulated motion"
    />
  );
}

export function MetricsTable({ gait }: { gait: GaitMetrics }) {
  const rows = spatiotemporalRows(gait);
  return (
    <div className="table-wrap">
      <table className="table metrics-table" data-testid="metrics-table">
        <caption>
          Spatio-temporal parameters (mean ± SD over {gait.n_strides.left} left and {gait.n_strides.right} right
          strides)
        </caption>
        <thead>
          <tr>
            <th scope="col">Parameter</th>
            <th scope="col">Left</th>
            <th scope="col">Right</th>
            <th scope="col">Both</th>
            <th scope="col">
              <abbr title="symmetry index, 100·(L − R) / mean(L, R)">SI %</abbr>
            </th>
          </tr>
        </thead>
        <tbody>
          {rows.map((r) => (
            <tr key={r.key}>
              <th scope="row">
                {r.label} <span className="unit">({r.unit})</span>
              </th>
              <td>{fmtMeanSd(r.left.mean, r.left.sd, r.digits)}</td>
              <td>{fmtMeanSd(r.right.mean, r.right.sd, r.digits)}</td>
              <td>{fmtNumber(r.both, r.digits)}</td>
              <td>{fmtNumber(r.symmetry, 1)}</td>
            </tr>
          ))}
        </tbody>
      </table>
      {gait.notes.length > 0 && (
        <ul className="notes">
          {gait.notes.map((n) => (
            <li key={n}>{n}</li>
          ))}
        </ul>
      )}
    </div>
  );
}

const EXPORTS: [string, string][] = [
  ["c3d", "C3D (joint centres, GRF, events)"],
  ["trc", "OpenSim TRC (joint centres)"],
  ["mot", "OpenSim MOT (joint angles, GRF)"],
  ["bvh", "BVH (SMPL hierarchy)"],
  ["csv", "CSV (tidy per-frame table)"],
];

export function Downloads({ runId, sessionId, artifacts }: { runId: number; sessionId: number; artifacts: Artifact[] }) {
  const base = `${API_BASE}/runs/${runId}`;
  const video = artifacts.find((a) => a.name === PREVIEW);
  return (
    <ul className="downloads" aria-label="Downloads">
      <li>
        <a href={`${base}/result.npz`} download>
          Results (result.npz)
        </a>
      </li>
      {EXPORTS.map(([fmt, label]) => (
        <li key={fmt}>
          <a href={`${base}/export.${fmt}`} download>
            {label}
          </a>
        </li>
      ))}
      {video && (
        <li>
          <a href={video.url} download>
            Preview video (MP4, {fmtBytes(video.size_bytes)})
          </a>
        </li>
      )}
      <li>
        <a href={`${API_BASE}/sessions/${sessionId}/file`} download>
          Session file as uploaded
        </a>
      </li>
    </ul>
  );
}

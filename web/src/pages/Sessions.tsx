// Sessions of the organization, newest first, each with its latest run's status and live
// progress.
import { useMemo } from "react";
import { Link, useSearchParams } from "react-router";
import type { Page, Run, SessionRecord, Subject } from "../api/types";
import { TERMINAL } from "../api/types";
import { useAuth } from "../auth";
import { ErrorNote } from "../components/Layout";
import { RunProgress, StatusChip } from "../components/Status";
import { useAsync, useLiveRun } from "../hooks";
import { fmtDate, fmtDuration } from "../lib/format";

const PAGE = 25;
/** Event streams held at once by the list (a browser allows ~6 connections per server);
 * further active runs are polled. */
const SSE_LIMIT = 3;

function LiveRun({ run, live, label }: { run: Run; live: boolean; label: string }) {
  const current = useLiveRun(run, live);
  if (!current) return null;
  return (
    <div className="run-cell">
      <StatusChip run={current} />
      {!TERMINAL.includes(current.status) && <RunProgress run={current} label={label} />}
    </div>
  );
}

export function SessionsPage() {
  const { api } = useAuth();
  const [params, setParams] = useSearchParams();
  const offset = Number(params.get("offset") ?? 0) || 0;
  const subjectId = params.get("subject_id");
  const sessions = useAsync(
    () => api.get<Page<SessionRecord>>("/sessions", { limit: PAGE, offset, subject_id: subjectId }),
    [api, offset, subjectId],
  );
  const subjects = useAsync(() => api.get<Page<Subject>>("/subjects", { limit: 200 }), [api]);
  const runs = useAsync(async () => {
    // the latest run of each listed session: the newest runs at once, the rest one by one
    const m = new Map<number, Run>();
    const page = sessions.data?.items ?? [];
    if (page.length === 0) return m;
    for (const r of (await api.get<Page<Run>>("/runs", { limit: 200 })).items)
      if (!m.has(r.session_id)) m.set(r.session_id, r); // newest first
    const missing = page.filter((s) => !m.has(s.id));
    const older = await Promise.all(
      missing.map((s) => api.get<Page<Run>>("/runs", { session_id: s.id, limit: 1 })),
    );
    for (const p of older) if (p.items[0]) m.set(p.items[0].session_id, p.items[0]);
    return m;
  }, [api, sessions.data]);

  const latest = runs.data ?? new Map<number, Run>();
  const streamed = useMemo(() => {
    const active = [...latest.values()].filter((r) => !TERMINAL.includes(r.status));
    return new Set(active.slice(0, SSE_LIMIT).map((r) => r.id));
  }, [latest]);
  const codes = useMemo(() => new Map((subjects.data?.items ?? []).map((s) => [s.id, s.code])), [subjects.data]);

  const go = (changes: Record<string, string | null>) => {
    const next = new URLSearchParams(params);
    for (const [k, v] of Object.entries(changes)) {
      if (v === null || v === "") next.delete(k);
      else next.set(k, v);
    }
    setParams(next);
  };

  const total = sessions.data?.total ?? 0;
  return (
    <section aria-labelledby="sessions-title">
      <div className="page-head">
        <h1 id="sessions-title">Sessions</h1>
        <Link className="btn btn-primary" to="/upload">
          Upload a session
        </Link>
      </div>
      <div className="toolbar">
        <label htmlFor="subject-filter">Subject</label>
        <select
          id="subject-filter"
          value={subjectId ?? ""}
          onChange={(e) => go({ subject_id: e.target.value || null, offset: null })}
        >
          <option value="">all subjects</option>
          {(subjects.data?.items ?? []).map((s) => (
            <option key={s.id} value={s.id}>
              {s.code}
            </option>
          ))}
        </select>
        <button type="button" className="btn btn-small" onClick={() => sessions.reload()}>
          Refresh
        </button>
      </div>
      <ErrorNote error={sessions.error ?? runs.error} />
      {sessions.data && total === 0 && (
        <p>
          No sessions yet. <Link to="/upload">Upload one</Link>.
        </p>
      )}
      {sessions.data && total > 0 && (
        <div className="table-wrap">
          <table className="table sessions-table">
            <caption className="sr-only">Sessions, newest first</caption>
            <thead>
              <tr>
                <th scope="col">Uploaded</th>
                <th scope="col">Subject</th>
                <th scope="col">File</th>
                <th scope="col">Duration</th>
                <th scope="col">Recorded</th>
                <th scope="col">Processing</th>
              </tr>
            </thead>
            <tbody>
              {sessions.data.items.map((s) => {
                const run = latest.get(s.id) ?? null;
                const code = s.subject_id ? (codes.get(s.subject_id) ?? `#${s.subject_id}`) : "–";
                return (
                  <tr key={s.id} data-session={s.id}>
                    <td>{fmtDate(s.uploaded_at)}</td>
                    <td>{code}</td>
                    <th scope="row">
                      {run ? (
                        <Link to={`/runs/${run.id}`} aria-label={`Open run ${run.id} of ${s.filename}`}>
                          {s.filename}
                        </Link>
                      ) : (
                        s.filename
                      )}
                    </th>
                    <td>{fmtDuration(s.duration_s)}</td>
                    <td>{fmtDate(s.recorded_at)}</td>
                    <td>
                      {run ? (
                        <LiveRun
                          key={run.id}
                          run={run}
                          live={streamed.has(run.id)}
                          label={`Progress of ${s.filename}`}
                        />
                      ) : (
                        <StatusChip run={null} />
                      )}
                    </td>
                  </tr>
                );
              })}
            </tbody>
          </table>
        </div>
      )}
      {total > PAGE && (
        <nav className="pager" aria-label="Pages of sessions">
          <button
            type="button"
            className="btn btn-small"
            disabled={offset === 0}
            onClick={() => go({ offset: String(Math.max(0, offset - PAGE)) })}
          >
            Newer
          </button>
          <span>
            {offset + 1}–{Math.min(total, offset + PAGE)} of {total}
          </span>
          <button
            type="button"
            className="btn btn-small"
            disabled={offset + PAGE >= total}
            onClick={() => go({ offset: String(offset + PAGE) })}
          >
            Older
          </button>
        </nav>
      )}
    </section>
  );
}

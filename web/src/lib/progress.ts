// Live progress of a run from its Server-Sent Events (`progress` events, then one `end`).
import { API_BASE } from "../api/client";
import { TERMINAL, type Run } from "../api/types";

export type Connection = "idle" | "connecting" | "open" | "reconnecting" | "closed";

export interface ProgressState {
  run: Run | null;
  connection: Connection;
  /** true once the run reached succeeded, failed or cancelled */
  ended: boolean;
  /** the last event id seen (the server numbers them) */
  lastId: number;
}

export type ProgressAction =
  | { type: "connect" }
  | { type: "open" }
  | { type: "event"; name: "progress" | "end"; run: Run; id?: number }
  | { type: "error" }
  | { type: "close" };

export const initialProgress = (run: Run | null = null): ProgressState => ({
  run,
  connection: "idle",
  ended: run !== null && TERMINAL.includes(run.status),
  lastId: 0,
});

/** The next state: events replace the run (never moving progress back within one attempt, as
 * a late event of a reconnection could), `end` or a terminal status closes the stream. */
export function progressReducer(state: ProgressState, action: ProgressAction): ProgressState {
  switch (action.type) {
    case "connect":
      return state.ended ? state : { ...state, connection: "connecting" };
    case "open":
      return state.ended ? state : { ...state, connection: "open" };
    case "error":
      return state.ended || state.connection === "closed"
        ? state
        : { ...state, connection: "reconnecting" };
    case "close":
      return { ...state, connection: "closed" };
    case "event": {
      if (state.ended) return state;
      const prev = state.run;
      let run = action.run;
      const sameAttempt = prev !== null && prev.id === run.id && prev.attempt === run.attempt;
      if (sameAttempt && !TERMINAL.includes(run.status) && run.progress < prev.progress) {
        run = { ...run, progress: prev.progress };
      }
      const ended = action.name === "end" || TERMINAL.includes(run.status);
      return {
        run,
        connection: ended ? "closed" : "open",
        ended,
        lastId: Math.max(state.lastId, action.id ?? state.lastId),
      };
    }
  }
}

const CLOSED = 2; // EventSource.CLOSED

export type EventSourceFactory = (url: string) => EventSource;

/** Follow a run's events, dispatching ProgressActions; returns a function that stops. The
 * stream authenticates with the key cookie (EventSource cannot send headers). */
export function watchRun(
  runId: number,
  dispatch: (a: ProgressAction) => void,
  open: EventSourceFactory = (url) => new EventSource(url),
): () => void {
  dispatch({ type: "connect" });
  const es = open(`${API_BASE}/runs/${runId}/events`);
  let done = false;
  const stop = () => {
    if (!done) {
      done = true;
      es.close();
      dispatch({ type: "close" });
    }
  };
  const onEvent = (name: "progress" | "end") => (e: Event) => {
    const msg = e as MessageEvent<string>;
    let run: Run;
    try {
      run = JSON.parse(msg.data) as Run;
    } catch {
      return;
    }
    const id = Number(msg.lastEventId);
    dispatch({ type: "event", name, run, id: Number.isFinite(id) ? id : undefined });
    if (name === "end") stop();
  };
  es.addEventListener("open", () => dispatch({ type: "open" }));
  es.addEventListener("progress", onEvent("progress"));
  es.addEventListener("end", onEvent("end"));
  es.addEventListener("error", () => {
    if (es.readyState === CLOSED) stop();
    else dispatch({ type: "error" });
  });
  return stop;
}

/** Overall progress as a percentage for display (0–100, one decimal). */
export function percent(run: Run | null): number {
  if (!run) return 0;
  if (run.status === "succeeded") return 100;
  return Math.round(Math.min(1, Math.max(0, run.progress)) * 1000) / 10;
}

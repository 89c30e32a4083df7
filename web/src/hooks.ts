// Small React hooks shared by the pages.
import { useCallback, useEffect, useReducer, useRef, useState } from "react";
import type { Run } from "./api/types";
import { TERMINAL } from "./api/types";
import { useAuth } from "./auth";
import { initialProgress, progressReducer, watchRun } from "./lib/progress";

export interface Async<T> {
  data: T | undefined;
  error: Error | undefined;
  loading: boolean;
  reload: () => void;
}

/** The result of an async function, re-run when `deps` change or on `reload()`. */
export function useAsync<T>(fn: () => Promise<T>, deps: unknown[]): Async<T> {
  const [state, setState] = useState<{ data?: T; error?: Error; loading: boolean }>({ loading: true });
  const [tick, setTick] = useState(0);
  useEffect(() => {
    let live = true;
    setState((s) => ({ ...s, loading: true }));
    fn().then(
      (data) => live && setState({ data, loading: false }),
      (error: Error) => live && setState({ error, loading: false }),
    );
    return () => {
      live = false;
    };
  }, [...deps, tick]);
  const reload = useCallback(() => setTick((t) => t + 1), []);
  return { data: state.data, error: state.error, loading: state.loading, reload };
}

const POLL_MS = 2000;

/** A run kept up to date: its event stream while it is queued or running (`live`), else, or
 * when the stream cannot be had, polling. */
export function useLiveRun(initial: Run | null, live = true): Run | null {
  const { api } = useAuth();
  const [state, dispatch] = useReducer(progressReducer, initial, initialProgress);
  const runId = initial?.id;
  const startedWith = useRef(initial);
  startedWith.current = initial;

  useEffect(() => {
    if (initial) dispatch({ type: "event", name: "progress", run: initial });
  }, [initial]);

  const ended = state.ended;
  const closed = state.connection === "closed";
  useEffect(() => {
    if (runId === undefined || ended || !live) return;
    return watchRun(runId, dispatch);
  }, [runId, ended, live]);

  useEffect(() => {
    if (runId === undefined || ended || (live && !closed)) return;
    const timer = setInterval(() => {
      api.get<Run>(`/runs/${runId}`).then(
        (run) => dispatch({ type: "event", name: TERMINAL.includes(run.status) ? "end" : "progress", run }),
        () => {},
      );
    }, POLL_MS);
    return () => clearInterval(timer);
  }, [api, runId, ended, live, closed]);

  return state.run ?? startedWith.current;
}

/** Whether the media query matches (re-rendering when it changes). */
export function useMedia(query: string): boolean {
  const get = () => typeof window !== "undefined" && window.matchMedia?.(query).matches === true;
  const [matches, setMatches] = useState(get);
  useEffect(() => {
    const mq = window.matchMedia?.(query);
    if (!mq) return;
    const on = () => setMatches(mq.matches);
    mq.addEventListener("change", on);
    return () => mq.removeEventListener("change", on);
  }, [query]);
  return matches;
}

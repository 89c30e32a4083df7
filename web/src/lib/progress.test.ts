import { describe, expect, it, vi } from "vitest";
import type { Run } from "../api/types";
import { initialProgress, percent, progressReducer, watchRun, type ProgressAction, type ProgressState } from "./progress";

const run = (over: Partial<Run> = {}): Run => ({
  id: 1,
  session_id: 1,
  status: "queued",
  stage: null,
  progress: 0,
  model_version: "m",
  timings: {},
  error: null,
  worker_host: null,
  attempt: 0,
  fps: null,
  num_frames: null,
  created_at: "",
  started_at: null,
  finished_at: null,
  deadline_at: "",
  links: {},
  ...over,
});

const play = (actions: ProgressAction[], start: ProgressState = initialProgress()) =>
  actions.reduce(progressReducer, start);

describe("progressReducer", () => {
  it("follows a run from queued to done", () => {
    const s = play([
      { type: "connect" },
      { type: "open" },
      { type: "event", name: "progress", run: run(), id: 1 },
      { type: "event", name: "progress", run: run({ status: "running", stage: "kinematics", progress: 0.3, attempt: 1 }), id: 2 },
      { type: "event", name: "progress", run: run({ status: "running", stage: "dynamics", progress: 0.6, attempt: 1 }), id: 3 },
    ]);
    expect(s.connection).toBe("open");
    expect(s.ended).toBe(false);
    expect(s.run?.stage).toBe("dynamics");
    expect(percent(s.run)).toBe(60);
    const done = progressReducer(s, { type: "event", name: "end", run: run({ status: "succeeded", progress: 1, attempt: 1 }), id: 4 });
    expect(done.ended).toBe(true);
    expect(done.connection).toBe("closed");
    expect(done.lastId).toBe(4);
    expect(percent(done.run)).toBe(100);
    // nothing after the end changes it
    expect(progressReducer(done, { type: "event", name: "progress", run: run({ status: "running" }) })).toBe(done);
    expect(progressReducer(done, { type: "error" })).toBe(done);
  });

  it("never moves progress back within one attempt, but does for a retry", () => {
    const at = (progress: number, attempt: number): ProgressAction => ({
      type: "event",
      name: "progress",
      run: run({ status: "running", progress, attempt }),
    });
    const s = play([at(0.5, 1), at(0.4, 1)]);
    expect(s.run?.progress).toBe(0.5);
    const retried = progressReducer(s, at(0.1, 2));
    expect(retried.run?.progress).toBe(0.1);
  });

  it("ends on a terminal status even without an end event", () => {
    const s = play([{ type: "event", name: "progress", run: run({ status: "failed", error: "boom" }) }]);
    expect(s.ended).toBe(true);
    expect(s.run?.error).toBe("boom");
  });

  it("marks a dropped stream as reconnecting, then open again", () => {
    const s = play([{ type: "connect" }, { type: "open" }, { type: "error" }]);
    expect(s.connection).toBe("reconnecting");
    expect(progressReducer(s, { type: "open" }).connection).toBe("open");
  });

  it("starts ended for a run already finished", () => {
    expect(initialProgress(run({ status: "cancelled" })).ended).toBe(true);
    expect(percent(null)).toBe(0);
  });
});

class FakeEventSource {
  readyState = 1;
  closed = false;
  listeners: Record<string, ((e: Event) => void)[]> = {};
  constructor(readonly url: string) {}
  addEventListener(name: string, fn: (e: Event) => void) {
    (this.listeners[name] ??= []).push(fn);
  }
  emit(name: string, data?: string, id = "") {
    const e = data === undefined ? new Event(name) : new MessageEvent(name, { data, lastEventId: id });
    for (const fn of this.listeners[name] ?? []) fn(e);
  }
  close() {
    this.closed = true;
    this.readyState = 2;
  }
}

describe("watchRun", () => {
  it("dispatches the stream's events and closes after end", () => {
    let es: FakeEventSource | null = null;
    const dispatch = vi.fn();
    const stop = watchRun(5, dispatch, (url) => (es = new FakeEventSource(url)) as unknown as EventSource);
    expect(es!.url).toBe("/api/v1/runs/5/events");
    es!.emit("open");
    es!.emit("progress", JSON.stringify(run({ id: 5, status: "running", progress: 0.25 })), "1");
    es!.emit("progress", "not json");
    es!.emit("end", JSON.stringify(run({ id: 5, status: "succeeded", progress: 1 })), "2");
    expect(es!.closed).toBe(true);
    const types = dispatch.mock.calls.map(([a]) => (a.type === "event" ? `${a.type}:${a.name}:${a.id}` : a.type));
    expect(types).toEqual(["connect", "open", "event:progress:1", "event:end:2", "close"]);
    stop(); // idempotent
    expect(dispatch).toHaveBeenCalledTimes(5);
  });

  it("closes when the server refuses the stream", () => {
    let es: FakeEventSource | null = null;
    const dispatch = vi.fn();
    watchRun(6, dispatch, (url) => (es = new FakeEventSource(url)) as unknown as EventSource);
    es!.emit("error"); // still connecting: the browser retries
    es!.readyState = 2; // e.g. 401: the browser gives up
    es!.emit("error");
    expect(dispatch.mock.calls.map(([a]) => a.type)).toEqual(["connect", "error", "close"]);
  });
});

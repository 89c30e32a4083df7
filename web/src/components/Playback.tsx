// Play / pause / scrub / speed for the time cursor, and the clock that drives playback.
import { useEffect, useSyncExternalStore, type KeyboardEvent } from "react";
import { SPEEDS, clock, type Timeline } from "../lib/timeline";

/** Advance the timeline with the display's frames while it plays. */
export function usePlaybackClock(timeline: Timeline): void {
  const { playing } = useSyncExternalStore(timeline.subscribe, timeline.getState);
  useEffect(() => {
    if (!playing) return;
    let last = performance.now();
    let id = requestAnimationFrame(function tick(now) {
      timeline.advance(Math.min(0.1, (now - last) / 1000));
      last = now;
      id = requestAnimationFrame(tick);
    });
    return () => cancelAnimationFrame(id);
  }, [playing, timeline]);
}

/** Keyboard shortcuts of a region showing the timeline: Space or K play/pause, arrows step a
 * frame (with Shift one second), Home / End. Returns true when the key was handled. */
export function handlePlaybackKey(timeline: Timeline, e: Pick<KeyboardEvent, "key" | "shiftKey">): boolean {
  switch (e.key) {
    case " ":
    case "k":
      timeline.toggle();
      return true;
    case "ArrowLeft":
      timeline.step(e.shiftKey ? -Math.round(timeline.fps) : -1);
      return true;
    case "ArrowRight":
      timeline.step(e.shiftKey ? Math.round(timeline.fps) : 1);
      return true;
    case "Home":
      timeline.seek(0);
      return true;
    case "End":
      timeline.seek(timeline.duration);
      return true;
    default:
      return false;
  }
}

export function PlaybackBar({ timeline }: { timeline: Timeline }) {
  const state = useSyncExternalStore(timeline.subscribe, timeline.getState);
  const step = 1 / timeline.fps;
  return (
    <div className="playback" role="group" aria-label="Playback">
      <button
        type="button"
        className="btn btn-small"
        aria-label="Back one frame"
        onClick={() => timeline.step(-1)}
      >
        ◀︎|
      </button>
      <button
        type="button"
        className="btn btn-primary btn-small play"
        aria-label={state.playing ? "Pause" : "Play"}
        aria-keyshortcuts="Space"
        onClick={() => timeline.toggle()}
      >
        {state.playing ? "❚❚" : "▶︎"}
      </button>
      <button
        type="button"
        className="btn btn-small"
        aria-label="Forward one frame"
        onClick={() => timeline.step(1)}
      >
        |▶︎
      </button>
      <input
        type="range"
        className="scrub"
        min={0}
        max={timeline.duration}
        step={step}
        value={state.time}
        aria-label="Time"
        aria-valuetext={`${clock(state.time)} of ${clock(timeline.duration)}`}
        onChange={(e) => timeline.seek(Number(e.target.value))}
      />
      <output className="clock" aria-live="off">
        {clock(state.time)} / {clock(timeline.duration)}
      </output>
      <label className="speed">
        <span>Speed</span>
        <select
          aria-label="Playback speed"
          value={state.speed}
          onChange={(e) => timeline.setSpeed(Number(e.target.value))}
        >
          {SPEEDS.map((s) => (
            <option key={s} value={s}>
              {s}×
            </option>
          ))}
        </select>
      </label>
    </div>
  );
}

// One time cursor shared by the 3D viewer, the plots and the video of a run.

export interface TimelineState {
  /** seconds from the first frame */
  time: number;
  playing: boolean;
  /** playback rate (1 = real time) */
  speed: number;
}

export const SPEEDS = [0.25, 0.5, 1, 2] as const;

/** A store of the run's time cursor: everyone reads it, anyone may seek. `subscribe` and
 * `getState` fit React's useSyncExternalStore. */
export class Timeline {
  readonly fps: number;
  readonly frames: number;
  private state: TimelineState = { time: 0, playing: false, speed: 1 };
  private readonly listeners = new Set<() => void>();

  constructor(frames: number, fps: number) {
    if (!(fps > 0)) throw new Error(`fps must be positive, got ${fps}`);
    if (!(frames >= 1)) throw new Error(`a timeline needs at least one frame, got ${frames}`);
    this.frames = Math.floor(frames);
    this.fps = fps;
  }

  /** Time of the last frame, s. */
  get duration(): number {
    return (this.frames - 1) / this.fps;
  }

  getState = (): TimelineState => this.state;

  subscribe = (listener: () => void): (() => void) => {
    this.listeners.add(listener);
    return () => this.listeners.delete(listener);
  };

  private set(next: Partial<TimelineState>): void {
    const merged = { ...this.state, ...next };
    if (
      merged.time === this.state.time &&
      merged.playing === this.state.playing &&
      merged.speed === this.state.speed
    )
      return;
    this.state = merged;
    for (const l of [...this.listeners]) l();
  }

  /** Move the cursor to `t` seconds (clamped to the recording). */
  seek(t: number): void {
    if (!Number.isFinite(t)) return;
    this.set({ time: Math.min(this.duration, Math.max(0, t)) });
  }

  /** Move by whole frames (negative: back), snapping to a frame. */
  step(frames: number): void {
    this.seek((this.frame() + Math.round(frames)) / this.fps);
  }

  play(): void {
    // from the end, playing starts over
    this.set({ playing: true, time: this.state.time >= this.duration ? 0 : this.state.time });
  }

  pause(): void {
    this.set({ playing: false });
  }

  toggle(): void {
    if (this.state.playing) this.pause();
    else this.play();
  }

  setSpeed(speed: number): void {
    if (!(speed > 0)) throw new Error(`speed must be positive, got ${speed}`);
    this.set({ speed });
  }

  /** Advance playback by `dt` seconds of wall time (speed applied); stops at the end. */
  advance(dt: number): void {
    if (!this.state.playing || !(dt > 0)) return;
    const t = this.state.time + dt * this.state.speed;
    if (t >= this.duration) this.set({ time: this.duration, playing: false });
    else this.set({ time: t });
  }

  /** Index of the frame shown at the cursor (nearest). */
  frame(time: number = this.state.time): number {
    return Math.min(this.frames - 1, Math.max(0, Math.round(time * this.fps)));
  }
}

/** "m:ss.s" for a time in seconds. */
export function clock(t: number): string {
  const s = Math.max(0, t);
  const m = Math.floor(s / 60);
  const rest = s - m * 60;
  return `${m}:${rest.toFixed(1).padStart(4, "0")}`;
}

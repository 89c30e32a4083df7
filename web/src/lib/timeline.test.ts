import { describe, expect, it, vi } from "vitest";
import { Timeline, clock } from "./timeline";

describe("Timeline", () => {
  it("clamps seeks to the recording and maps time to frames", () => {
    const t = new Timeline(601, 60); // 10 s
    expect(t.duration).toBeCloseTo(10);
    t.seek(-3);
    expect(t.getState().time).toBe(0);
    t.seek(99);
    expect(t.getState().time).toBeCloseTo(10);
    expect(t.frame()).toBe(600);
    t.seek(2.508);
    expect(t.frame()).toBe(150);
    t.seek(Number.NaN);
    expect(t.getState().time).toBeCloseTo(2.508);
  });

  it("notifies every subscriber once per change, and not for no change", () => {
    const t = new Timeline(100, 50);
    const a = vi.fn();
    const b = vi.fn();
    const unsubscribe = t.subscribe(a);
    t.subscribe(b);
    t.seek(1);
    t.seek(1);
    expect(a).toHaveBeenCalledTimes(1);
    expect(b).toHaveBeenCalledTimes(1);
    unsubscribe();
    t.seek(0.5);
    expect(a).toHaveBeenCalledTimes(1);
    expect(b).toHaveBeenCalledTimes(2);
  });

  it("plays at the chosen speed and stops at the end", () => {
    const t = new Timeline(61, 60); // 1 s
    t.advance(0.5);
    expect(t.getState().time).toBe(0); // paused: nothing moves
    t.play();
    t.setSpeed(0.5);
    t.advance(0.4);
    expect(t.getState().time).toBeCloseTo(0.2);
    t.setSpeed(2);
    t.advance(0.3);
    expect(t.getState().time).toBeCloseTo(0.8);
    t.advance(0.3);
    expect(t.getState()).toMatchObject({ time: 1, playing: false });
    t.play(); // from the end: starts over
    expect(t.getState()).toMatchObject({ time: 0, playing: true });
    t.toggle();
    expect(t.getState().playing).toBe(false);
    expect(() => t.setSpeed(0)).toThrow(/positive/);
  });

  it("steps whole frames", () => {
    const t = new Timeline(10, 10);
    t.step(3);
    expect(t.frame()).toBe(3);
    expect(t.getState().time).toBeCloseTo(0.3);
    t.step(-10);
    expect(t.frame()).toBe(0);
    t.step(100);
    expect(t.frame()).toBe(9);
  });

  it("refuses a timeline without frames or rate", () => {
    expect(() => new Timeline(0, 60)).toThrow(/frame/);
    expect(() => new Timeline(10, 0)).toThrow(/fps/);
  });
});

describe("clock", () => {
  it("formats minutes and tenths", () => {
    expect(clock(0)).toBe("0:00.0");
    expect(clock(9.96)).toBe("0:10.0");
    expect(clock(75.25)).toBe("1:15.3");
  });
});

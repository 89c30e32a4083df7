import { describe, expect, it } from "vitest";
import type { FramesOut } from "../api/types";
import { BONES, NUM_JOINTS, PARENTS, boneSegments, heightRange, jointAt, motionFromFrames, sideOf, toThree } from "./skeleton";

/** A page of frames where joint j of frame f sits at (f, j / 10, 1 + j / 100) (z up). */
function page(start: number, stop: number, extra: Record<string, unknown> = {}): FramesOut {
  const frames = Array.from({ length: stop - start }, (_, k) => start + k);
  return {
    run_id: 1,
    fps: 60,
    num_frames: 10,
    start,
    stop,
    fields: {
      joint_pos: frames.map((f) => Array.from({ length: NUM_JOINTS }, (_, j) => [f, j / 10, 1 + j / 100])),
      grf: frames.map(() => [[0, 0, 700], [10, -20, 0]]),
      contact: frames.map((f) => [f % 2, 1 - (f % 2)]),
      source: frames.map((f) => (f === 3 ? 1 : 0)),
      ...extra,
    },
  };
}

describe("toThree", () => {
  it("maps z up to y up with a proper rotation (left stays left)", () => {
    expect(toThree(1, 0, 0)).toEqual([1, 0, -0]);
    expect(toThree(0, 0, 1)).toEqual([0, 1, -0]);
    expect(toThree(0, 1, 0)).toEqual([0, 0, -1]);
    // forward × left = up in both frames
    const [f, l, u] = [toThree(1, 0, 0), toThree(0, 1, 0), toThree(0, 0, 1)];
    const cross = [f[1] * l[2] - f[2] * l[1], f[2] * l[0] - f[0] * l[2], f[0] * l[1] - f[1] * l[0]];
    expect(cross.map((x) => x + 0)).toEqual(u.map((x) => x + 0));
  });
});

describe("the SMPL tree", () => {
  it("has 23 bones to each joint's parent and sides by name", () => {
    expect(BONES).toHaveLength(23);
    for (const [c, p] of BONES) expect(PARENTS[c]).toBe(p);
    expect(sideOf(7)).toBe("left");
    expect(sideOf(21)).toBe("right");
    expect(sideOf(15)).toBe("center");
  });
});

describe("motionFromFrames", () => {
  it("joins pages and converts every point", () => {
    const m = motionFromFrames([page(0, 4), page(4, 10)]);
    expect(m.frames).toBe(10);
    expect(m.fps).toBe(60);
    expect(m.joints).toHaveLength(10 * NUM_JOINTS * 3);
    const [x, y, z] = jointAt(m, 7, 5);
    expect(x).toBeCloseTo(7);
    expect(y).toBeCloseTo(1.05); // z up → y up
    expect(z).toBeCloseTo(-0.5); // y left → −z
    expect(Array.from(m.grf!.slice(0, 6))).toEqual([0, 700, -0, 10, 0, 20]);
    expect(Array.from(m.contact!.slice(0, 4))).toEqual([0, 1, 1, 0]);
    expect(m.recovered![3]).toBe(1);
  });

  it("gives bone segments from child to parent", () => {
    const m = motionFromFrames([page(0, 2)]);
    const seg = boneSegments(m, 1);
    expect(seg).toHaveLength(23 * 6);
    const b = BONES.findIndex(([c]) => c === 4); // left knee → left hip
    expect(Array.from(seg.slice(b * 6, b * 6 + 6)).map((v) => Math.round(v * 1000) / 1000)).toEqual([
      1, 1.04, -0.4, 1, 1.01, -0.1,
    ]);
    const [lo, hi] = heightRange(m);
    expect(lo).toBeCloseTo(1);
    expect(hi).toBeCloseTo(1.23);
  });

  it("names what is wrong with bad frames", () => {
    expect(() => motionFromFrames([])).toThrow(/no frames/);
    expect(() => motionFromFrames([page(0, 2), page(3, 5)])).toThrow(/not contiguous/);
    expect(() => motionFromFrames([page(0, 2, { joint_pos: [[[0, 0, 0]], [[0, 0, 0]]] })])).toThrow(/24 × 3/);
    expect(() => motionFromFrames([page(0, 1, { joint_pos: [Array.from({ length: 24 }, () => [0, "x", 0])] })])).toThrow(
      /non-numeric/,
    );
    const noPos = page(0, 2);
    delete noPos.fields.joint_pos;
    expect(() => motionFromFrames([noPos])).toThrow(/no joint_pos/);
  });

  it("leaves out what the run lacks", () => {
    const p = page(0, 2);
    delete p.fields.grf;
    delete p.fields.source;
    const m = motionFromFrames([p]);
    expect(m.grf).toBeNull();
    expect(m.recovered).toBeNull();
  });
});

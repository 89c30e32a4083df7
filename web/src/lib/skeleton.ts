// Frames of a run (GET /runs/{id}/frames) as a skeleton for three.js: the 24-joint SMPL tree,
// converted from the platform's world (x forward, y left, z up) to three.js's (y up).
import type { FramesOut } from "../api/types";

export const JOINT_NAMES = [
  "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
  "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar",
  "right_collar", "head", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
  "left_wrist", "right_wrist", "left_hand", "right_hand",
] as const;
export const PARENTS = [
  -1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21,
] as const;
export const NUM_JOINTS = 24;
export const FOOT_JOINTS = [7, 8] as const; // left, right ankle (the insoles' bodies)

export type Side = "left" | "right" | "center";
export const sideOf = (joint: number): Side =>
  JOINT_NAMES[joint].startsWith("left_") ? "left" : JOINT_NAMES[joint].startsWith("right_") ? "right" : "center";

/** [child, parent] of each of the 23 bones. */
export const BONES: ReadonlyArray<readonly [number, number]> = PARENTS.flatMap((p, j) =>
  p >= 0 ? [[j, p] as const] : [],
);

/** A platform world point (z up) in three.js coordinates (y up): (x, y, z) → (x, z, −y). A
 * proper rotation, so left stays left. */
export function toThree(x: number, y: number, z: number): [number, number, number] {
  return [x, z, -y];
}

/** A run's motion, ready to draw: joint positions (three.js frame) per frame, and per foot
 * the simulated GRF vector (three.js frame, N), contact and the fall-recovery flag. */
export interface Motion {
  frames: number;
  fps: number;
  /** frames × 24 × 3 */
  joints: Float32Array;
  /** frames × 2 × 3, or null when the run has no simulated GRF */
  grf: Float32Array | null;
  /** frames × 2 (0/1) */
  contact: Float32Array | null;
  /** frames: 1 where the frame came from fall recovery */
  recovered: Float32Array | null;
}

function flatten(name: string, value: unknown, trailing: number[], frames: number): Float32Array {
  const size = trailing.reduce((a, b) => a * b, 1);
  const out = new Float32Array(frames * size);
  if (!Array.isArray(value) || value.length !== frames)
    throw new Error(`frames field ${name} should have ${frames} frames`);
  let k = 0;
  const walk = (v: unknown, depth: number): void => {
    if (depth === trailing.length) {
      if (typeof v !== "number" || !Number.isFinite(v))
        throw new Error(`frames field ${name} has a non-numeric value`);
      out[k++] = v;
      return;
    }
    if (!Array.isArray(v) || v.length !== trailing[depth])
      throw new Error(`frames field ${name} should be frames × ${trailing.join(" × ")}`);
    for (const x of v) walk(x, depth + 1);
  };
  for (const f of value) walk(f, 0);
  return out;
}

/** Convert points (n × 3, platform frame) in place to three.js's frame. */
function convertPoints(a: Float32Array): Float32Array {
  for (let i = 0; i < a.length; i += 3) {
    const [x, y, z] = toThree(a[i], a[i + 1], a[i + 2]);
    a[i] = x;
    a[i + 1] = y;
    a[i + 2] = z;
  }
  return a;
}

/** The motion of consecutive frame pages (in order, starting at frame 0). */
export function motionFromFrames(pages: FramesOut[]): Motion {
  if (pages.length === 0) throw new Error("no frames");
  const fps = pages[0].fps ?? 60;
  const frames = pages.reduce((n, p) => n + (p.stop - p.start), 0);
  let expected = 0;
  for (const p of pages) {
    if (p.start !== expected) throw new Error(`frame pages are not contiguous at frame ${p.start}`);
    expected = p.stop;
  }
  const joined = (name: string, trailing: number[]): Float32Array | null => {
    if (!pages.every((p) => name in p.fields)) return null;
    const parts = pages.map((p) => flatten(name, p.fields[name], trailing, p.stop - p.start));
    const out = new Float32Array(parts.reduce((n, a) => n + a.length, 0));
    let at = 0;
    for (const a of parts) {
      out.set(a, at);
      at += a.length;
    }
    return out;
  };
  const jointPos = joined("joint_pos", [NUM_JOINTS, 3]);
  if (!jointPos) throw new Error("the run's frames have no joint_pos");
  const grf = joined("grf", [2, 3]);
  const source = joined("source", []);
  return {
    frames,
    fps,
    joints: convertPoints(jointPos),
    grf: grf ? convertPoints(grf) : null,
    contact: joined("contact", [2]),
    recovered: source,
  };
}

/** Position of joint `j` at `frame` (three.js frame). */
export function jointAt(m: Motion, frame: number, j: number): [number, number, number] {
  const i = (frame * NUM_JOINTS + j) * 3;
  return [m.joints[i], m.joints[i + 1], m.joints[i + 2]];
}

/** The 23 bones at `frame` as line segments: (child xyz, parent xyz) × 23. */
export function boneSegments(m: Motion, frame: number, out = new Float32Array(BONES.length * 6)): Float32Array {
  const base = frame * NUM_JOINTS * 3;
  BONES.forEach(([c, p], b) => {
    for (let k = 0; k < 3; k++) {
      out[b * 6 + k] = m.joints[base + c * 3 + k];
      out[b * 6 + 3 + k] = m.joints[base + p * 3 + k];
    }
  });
  return out;
}

/** Lowest and highest point over the whole motion along three.js's y (up), for framing. */
export function heightRange(m: Motion): [number, number] {
  let lo = Infinity;
  let hi = -Infinity;
  for (let i = 1; i < m.joints.length; i += 3) {
    lo = Math.min(lo, m.joints[i]);
    hi = Math.max(hi, m.joints[i]);
  }
  return [lo, hi];
}

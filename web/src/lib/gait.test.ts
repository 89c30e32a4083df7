import { describe, expect, it } from "vitest";
import type { GaitMetrics } from "../api/types";
import { REPORT_CURVES, SPATIOTEMPORAL, bandOf, curveOf, spatiotemporalRows } from "./gait";
import { fmtMeanSd, localInputToIso } from "./format";

const gait = {
  speed_mps: 1.2,
  cadence_spm: 110,
  left: { n_strides: 3, speed_mps: 1.25, cadence_spm: 111, sd: { speed_mps: 0.05, cadence_spm: 2 } },
  right: { n_strides: 2, speed_mps: 1.15, cadence_spm: null, sd: { speed_mps: null } },
  symmetry_index_pct: { step_length_m: 4.2 },
  n_strides: { left: 3, right: 2 },
  cycle_samples: 3,
  curves: { knee: { flexion: { left: { n: 3, mean: [1, 2, 3], sd: [0.5, 0.5, 0.5] }, right: { n: 0, mean: null, sd: null } } } },
  moments: null,
} as unknown as GaitMetrics;

describe("spatiotemporalRows", () => {
  it("gives every parameter with left, right, both and symmetry", () => {
    const rows = spatiotemporalRows(gait);
    expect(rows.map((r) => r.key)).toEqual(SPATIOTEMPORAL.map((r) => r.key));
    const speed = rows[0];
    expect(speed).toMatchObject({ left: { mean: 1.25, sd: 0.05 }, right: { mean: 1.15, sd: null }, both: 1.2 });
    expect(rows.find((r) => r.key === "cadence_spm")!.right.mean).toBeNull();
    expect(rows.find((r) => r.key === "step_length_m")!.symmetry).toBe(4.2);
    expect(fmtMeanSd(speed.left.mean, speed.left.sd)).toBe("1.25 ± 0.05");
    expect(fmtMeanSd(null, 1)).toBe("–");
  });
});

describe("curves", () => {
  it("finds a report curve and its ± SD band", () => {
    const spec = REPORT_CURVES.find((c) => c.joint === "knee")!;
    const c = curveOf(gait, spec)!;
    expect(bandOf(c.left, 3)).toEqual([[1, 2, 3], [0.5, 1.5, 2.5], [1.5, 2.5, 3.5]]);
    expect(bandOf(c.right, 3)).toEqual([[null, null, null], [null, null, null], [null, null, null]]);
    expect(curveOf(gait, REPORT_CURVES.find((s) => s.group === "moments")!)).toBeNull();
  });
});

describe("localInputToIso", () => {
  it("adds the browser's timezone offset", () => {
    const iso = localInputToIso("2026-03-01T09:30");
    expect(iso).toMatch(/^2026-03-01T09:30:00[+-]\d\d:\d\d$/);
    expect(new Date(iso).getTime()).toBe(new Date("2026-03-01T09:30").getTime());
    expect(localInputToIso("")).toBe("");
  });
});

import { cleanup, render, screen, within } from "@testing-library/react";
import { afterEach, describe, expect, it } from "vitest";
import type { SessionRecord } from "../api/types";
import { calibrationRows, flagged } from "../lib/calibration";
import { CalibrationQuality } from "./CalibrationQuality";

const clock = { clock_offset_s: 1.2345, clock_drift_ppm: -42.5, clock_method: "1 sync event" };
const imu = (g: number, h: number, extra = {}) => ({
  model: "watch",
  calibration: { gravity_axis_deg: g, heading_spread_deg: h, heading_deg: 12.0, ...clock, ...extra },
});
const insole = (ratio: number | null, share: number, extra = {}) => ({
  calibration: { scale: 0.9, body_weight_ratio_single_support: ratio, quiet_stance_share: share, ...clock, ...extra },
});

const RIGHT_WARNINGS = ["1.50 body weights in single support (expected 0.8–1.2)", "carries 75 % of the body weight"];
/** meta.devices as services/sensors/devices/calibrate.py stores it. */
const devices = {
  left_wrist: imu(0.16, 0.8),
  right_wrist: imu(0.26, 0.9),
  left_foot: imu(0.04, 1.0),
  right_foot: imu(0.03, 0.6),
  left: insole(0.96, 0.25, { warnings: ["carries 25 % of the body weight in the still standing (expected 30–70 %)"] }),
  right: insole(0.97, 0.75, { warnings: RIGHT_WARNINGS }),
};

const session = (meta: SessionRecord["meta"]): SessionRecord => ({
  id: 1, subject_id: null, recorded_at: null, uploaded_at: "", sha256: "", format: "npz", filename: "walk.npz",
  size_bytes: 1, duration_s: 10, sample_rate_hz: 60, meta, notes: "",
});

afterEach(cleanup);

describe("calibration quality", () => {
  it("reads the residuals of every calibrated device in the session's order", () => {
    const rows = calibrationRows({ devices });
    expect(rows.map((r) => r.device)).toEqual(["left_wrist", "right_wrist", "left_foot", "right_foot", "left", "right"]);
    expect(rows[0]).toMatchObject({ kind: "imu", gravityAxisDeg: 0.16, headingSpreadDeg: 0.8, bodyWeightRatio: null });
    expect(rows[0].clockOffsetMs).toBeCloseTo(1234.5);
    expect(rows[5]).toMatchObject({ kind: "insole", bodyWeightRatio: 0.97, quietStanceShare: 0.75, gravityAxisDeg: null });
    expect(flagged(rows)).toBe(2);
  });

  it("shows nothing for a session uploaded as format v1", () => {
    expect(calibrationRows({ devices: { left_wrist: { model: "virtual IMU" } } })).toEqual([]);
    expect(calibrationRows({})).toEqual([]);
    const { container } = render(<CalibrationQuality session={session({ devices: { left: { model: "x" } } })} />);
    expect(container.innerHTML).toBe("");
  });

  it("tabulates the residuals and the warnings by device", () => {
    render(<CalibrationQuality session={session({ devices })} />);
    const card = screen.getByRole("region", { name: "Calibration quality" });
    expect(within(card).getByRole("status").textContent).toBe("2 devices to check: see the notes below.");
    const wrist = within(card).getByRole("row", { name: /Left wrist/ });
    expect(wrist.textContent).toContain("0.16");
    expect(wrist.textContent).toContain("1234.5 ms · -42.5 ppm");
    expect(within(wrist).getByText("ok")).toBeTruthy();
    const right = within(card).getByRole("row", { name: /Right insole/ });
    expect(right.className).toBe("row-warn");
    expect(within(right).getAllByRole("listitem").map((li) => li.textContent)).toEqual(RIGHT_WARNINGS);
    expect(right.textContent).toContain("75");
  });

  it("shows how well an insole on its own clock was aligned by its events", () => {
    const own = { clock_events: 2, clock_spread_ms: 3.25, clock_method: "2 force events paired with left_foot's impacts" };
    const rows = calibrationRows({ devices: { ...devices, left: insole(0.96, 0.5, own) } });
    expect(rows[4]).toMatchObject({ clockEvents: 2, clockSpreadMs: 3.25 });
    expect(rows[0]).toMatchObject({ clockEvents: null, clockSpreadMs: null });
    render(<CalibrationQuality session={session({ devices: { ...devices, left: insole(0.96, 0.5, own) } })} />);
    const left = screen.getByRole("row", { name: /Left insole/ });
    expect(left.textContent).toContain("± 3.3 ms over 2 events");
    expect(screen.getByRole("row", { name: /Left wrist/ }).textContent).not.toContain("events");
  });

  it("says so when every residual is within its limit", () => {
    const clean = { ...devices, left: insole(0.96, 0.5), right: insole(null, 0.5) };
    render(<CalibrationQuality session={session({ devices: clean })} />);
    expect(screen.getByRole("status").textContent).toMatch(/every residual is within its limit/);
    expect(screen.getByRole("row", { name: /Right insole/ }).textContent).toContain("–");
  });
});

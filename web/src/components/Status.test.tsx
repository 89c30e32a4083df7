import { cleanup, render, screen } from "@testing-library/react";
import { afterEach, describe, expect, it } from "vitest";
import type { Run } from "../api/types";
import { RunProgress, StatusChip, stageLabel } from "./Status";

const run = (over: Partial<Run>): Run => ({ id: 1, session_id: 1, status: "running", stage: null, progress: 0, model_version: "", timings: {}, error: null, worker_host: null, attempt: 1, fps: null, num_frames: null, created_at: "", started_at: null, finished_at: null, deadline_at: "", links: {}, ...over });

afterEach(cleanup);

describe("run status", () => {
  it("names each stage for people", () => {
    expect(stageLabel(run({ status: "queued" }))).toBe("waiting for a worker");
    expect(stageLabel(run({ stage: "render" }))).toBe("rendering the preview video");
    expect(stageLabel(run({ stage: "new-stage" }))).toBe("stage: new-stage");
    expect(stageLabel(run({ status: "failed", error: "processing failed in stage dynamics" }))).toMatch(/dynamics/);
  });

  it("labels the chip and the progress bar", () => {
    render(
      <>
        <StatusChip run={run({ status: "succeeded" })} />
        <RunProgress run={run({ stage: "dynamics", progress: 0.625 })} label="Progress of walk.npz" />
      </>,
    );
    expect(screen.getByText("Done").getAttribute("data-status")).toBe("succeeded");
    const bar = screen.getByRole("progressbar", { name: "Progress of walk.npz" });
    expect(bar.getAttribute("value")).toBe("62.5");
    expect(bar.getAttribute("aria-valuetext")).toBe("63 % — simulating the physics (DynamicsNet)");
  });
});

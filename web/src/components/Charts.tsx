// Plots with uPlot: per-frame series against time (sharing the run's time cursor) and gait
// cycle curves (mean ± SD per side) for the report.
import { useEffect, useRef } from "react";
import uPlot from "uplot";
import type { SideCurves } from "../api/types";
import { bandOf } from "../lib/gait";
import type { Timeline } from "../lib/timeline";

export const SIDE_COLORS = { left: "#1f6fd1", right: "#e0731b" } as const;

export interface SeriesSpec {
  label: string;
  values: (number | null)[];
  color: string;
  dash?: number[];
}

interface ChartProps {
  title: string;
  /** a sentence for screen readers: what the plot shows */
  description: string;
  options: Omit<uPlot.Options, "width" | "height">;
  data: uPlot.AlignedData;
  height: number;
  testId?: string;
  /** called with the chart once made (and null when it goes) */
  onChart?: (u: uPlot | null) => void;
  /** fixed width in CSS px (print); default: the container's */
  width?: number;
}

/** A uPlot chart in a labelled figure, sized to its container. */
export function Chart({ title, description, options, data, height, testId, onChart, width }: ChartProps) {
  const box = useRef<HTMLDivElement>(null);
  useEffect(() => {
    const el = box.current!;
    const w = () => width ?? Math.max(200, el.clientWidth);
    const u = new uPlot({ ...options, width: w(), height }, data, el);
    onChart?.(u);
    const ro = width
      ? null
      : new ResizeObserver(() => {
          if (Math.abs(u.width - w()) > 1) u.setSize({ width: w(), height });
        });
    ro?.observe(el);
    return () => {
      ro?.disconnect();
      onChart?.(null);
      u.destroy();
    };
    // options and data are made by the caller per data set
  }, [options, data, height, width]);
  return (
    <figure className="chart" data-testid={testId}>
      <figcaption>{title}</figcaption>
      <div ref={box} className="chart-box" role="img" aria-label={`${title}: ${description}`} />
    </figure>
  );
}

const fixed = (digits: number) => (_: uPlot, v: number | null) => (v === null || v === undefined ? "–" : v.toFixed(digits));

interface TimePlotProps {
  title: string;
  unit: string;
  time: number[];
  series: SeriesSpec[];
  timeline: Timeline;
  /** plots with the same key share the hover cursor */
  syncKey: string;
  testId?: string;
}

/** Per-frame series against time; a line marks the time cursor, a click moves it there. */
export function TimePlot({ title, unit, time, series, timeline, syncKey, testId }: TimePlotProps) {
  const chart = useRef<uPlot | null>(null);
  const line = useRef<HTMLDivElement | null>(null);

  const place = () => {
    const u = chart.current;
    if (!u || !line.current) return;
    const x = u.valToPos(timeline.getState().time, "x");
    line.current.style.transform = `translateX(${x}px)`;
  };

  useEffect(() => timeline.subscribe(place));

  const options = useRef<Omit<uPlot.Options, "width" | "height"> | null>(null);
  const data = useRef<uPlot.AlignedData | null>(null);
  const key = JSON.stringify([title, unit, series.map((s) => s.label), time.length, syncKey]);
  const made = useRef<string>("");
  if (made.current !== key || !options.current || !data.current) {
    made.current = key;
    options.current = {
      scales: { x: { time: false } },
      axes: [
        { label: "time (s)", size: 36, labelSize: 16 },
        { label: unit, size: 48, labelSize: 16 },
      ],
      series: [
        { label: "time (s)", value: fixed(2) },
        ...series.map((s) => ({ label: s.label, stroke: s.color, width: 1.5, dash: s.dash, value: fixed(1) })),
      ],
      cursor: { sync: { key: syncKey }, drag: { x: false, y: false } },
      legend: { live: true },
    };
    data.current = [time, ...series.map((s) => s.values)] as uPlot.AlignedData;
  }

  const onChart = (u: uPlot | null) => {
    chart.current = u;
    if (!u) return;
    const l = document.createElement("div");
    l.className = "time-cursor";
    l.setAttribute("aria-hidden", "true");
    u.over.appendChild(l);
    line.current = l;
    u.over.addEventListener("click", () => {
      const left = u.cursor.left;
      if (left !== undefined && left >= 0) timeline.seek(u.posToVal(left, "x"));
    });
    // re-place the cursor whenever the chart is redrawn (resizes)
    u.hooks.draw = [...(u.hooks.draw ?? []), place];
    place();
  };

  return (
    <Chart
      title={title}
      description={`${series.map((s) => s.label).join(", ")} in ${unit} over the recording; click to move the time cursor`}
      options={options.current}
      data={data.current}
      height={170}
      testId={testId}
      onChart={onChart}
    />
  );
}

interface CyclePlotProps {
  title: string;
  unit: string;
  curves: SideCurves;
  samples: number;
  width?: number;
  height?: number;
  testId?: string;
}

/** Left and right mean ± SD over 0–100 % of the gait cycle. */
export function CyclePlot({ title, unit, curves, samples, width, height = 150, testId }: CyclePlotProps) {
  const made = useRef<{ key: string; options: Omit<uPlot.Options, "width" | "height">; data: uPlot.AlignedData } | null>(null);
  const key = JSON.stringify([title, curves.left.n, curves.right.n, curves.left.mean?.[0], curves.right.mean?.[0]]);
  if (!made.current || made.current.key !== key) {
    const x = Array.from({ length: samples }, (_, i) => (100 * i) / (samples - 1));
    const [lm, llo, lhi] = bandOf(curves.left, samples);
    const [rm, rlo, rhi] = bandOf(curves.right, samples);
    const band = (label: string): uPlot.Series => ({ label, stroke: "transparent", width: 0, value: fixed(1), points: { show: false } });
    made.current = {
      key,
      options: {
        scales: { x: { time: false, range: [0, 100] } },
        axes: [
          { label: "% gait cycle", size: 30, labelSize: 14, font: "10px system-ui", labelFont: "10px system-ui" },
          { label: unit, size: 40, labelSize: 14, font: "10px system-ui", labelFont: "10px system-ui" },
        ],
        series: [
          { label: "% cycle", value: fixed(0) },
          { label: `left (n=${curves.left.n})`, stroke: SIDE_COLORS.left, width: 1.5, value: fixed(1) },
          band("left − SD"),
          band("left + SD"),
          { label: `right (n=${curves.right.n})`, stroke: SIDE_COLORS.right, width: 1.5, value: fixed(1) },
          band("right − SD"),
          band("right + SD"),
        ],
        bands: [
          { series: [3, 2], fill: "rgba(31, 111, 209, 0.18)" },
          { series: [6, 5], fill: "rgba(224, 115, 27, 0.18)" },
        ],
        legend: { show: false },
        cursor: { show: false },
      },
      data: [x, lm, llo, lhi, rm, rlo, rhi] as uPlot.AlignedData,
    };
  }
  return (
    <Chart
      title={`${title} (${unit})`}
      description={`left ${curves.left.n} and right ${curves.right.n} strides, mean and one standard deviation over the gait cycle`}
      options={made.current.options}
      data={made.current.data}
      height={height}
      width={width}
      testId={testId}
    />
  );
}

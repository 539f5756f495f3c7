// uPlot charts of the console: live loss curves (append-only) and the Fig. 4 chart from a bench JSON.
import uPlot from "uplot";
import "uplot/dist/uPlot.min.css";
import { AlignedSeries, fig4Data, type Point, type SeriesInfo } from "./series";
import { fmtNumber } from "./format";

export const RUN_COLORS = ["#5ec8e5", "#f2a541", "#7bd88f", "#c792ea", "#ff7a90", "#e5c07b", "#8fa8ff", "#4fd1c5"];
const PRETRAIN_SHADES = ["#8a94a6", "#a7b0bf", "#c3cad4", "#6f7a8c", "#d8dde5"];

const axisStyle = { stroke: "#aab3c2", grid: { stroke: "#2a313c", width: 1 }, ticks: { stroke: "#2f3642" } };

function logRange(_u: uPlot, min: number | null, max: number | null): uPlot.Range.MinMax {
  if (min == null || max == null || !Number.isFinite(min) || !Number.isFinite(max) || min <= 0) return [1e-4, 1];
  return uPlot.rangeLog(min, max, 10, true) as uPlot.Range.MinMax;
}

function baseOpts(el: HTMLElement, height: number, xLabel: string, yLabel: string): uPlot.Options {
  return {
    width: Math.max(320, el.clientWidth),
    height,
    legend: { show: true, live: false },
    cursor: { drag: { x: true, y: false }, focus: { prox: 24 } },
    focus: { alpha: 0.35 },
    scales: { x: { time: false }, y: { distr: 3, range: logRange } },
    axes: [
      { ...axisStyle, label: xLabel, labelSize: 18, size: 30, incrs: [1, 2, 5, 10, 20, 50, 100, 200, 500, 1000] },
      { ...axisStyle, label: yLabel, labelSize: 18, size: 56, values: (_u, vals) => vals.map((v) => fmtNumber(v, 2)) },
    ],
    series: [{ label: xLabel }],
  };
}

function watchSize(el: HTMLElement, plot: () => uPlot | null, height: number): void {
  new ResizeObserver(() => {
    const p = plot();
    if (p && el.clientWidth > 0) p.setSize({ width: el.clientWidth, height });
  }).observe(el);
}

/** Live loss curves of the ticked runs; `append` adds one point and redraws once per frame. */
export class LossChart {
  readonly series = new AlignedSeries(0);
  private readonly plot: uPlot;
  private pending = false;
  setDataCalls = 0;
  colorOf: (run: string) => string = () => RUN_COLORS[0]!;

  constructor(readonly el: HTMLElement) {
    this.plot = new uPlot(baseOpts(el, 300, "epoch", "loss (MSE)"), [[]], el);
    watchSize(el, () => this.plot, 300);
  }

  private seriesOpts(info: SeriesInfo): uPlot.Series {
    const color = this.colorOf(info.run);
    const base = { label: `${info.run} · ${info.label}`, spanGaps: true, points: { show: false },
      value: (_u: uPlot, v: number | null) => (v == null ? "–" : fmtNumber(v, 4)) };
    if (info.kind === "pretrain") {
      const shade = PRETRAIN_SHADES[((info.layer ?? 1) - 1) % PRETRAIN_SHADES.length]!;
      return { ...base, stroke: shade, width: 1.5, dash: [5, 4], points: { show: true, size: 7, fill: shade } };
    }
    if (info.kind === "train") return { ...base, stroke: color, width: 1.25, dash: [2, 3] };
    return { ...base, stroke: color, width: 2.25 };
  }

  append(info: SeriesInfo, x: number, value: Point): void {
    const { col, added } = this.series.append(info, x, value);
    if (added) this.plot.addSeries(this.seriesOpts(info), col + 1);
    this.schedule();
  }

  removeRun(run: string): void {
    for (const col of this.series.removeRun(run)) this.plot.delSeries(col + 1);
    this.schedule();
  }

  setSmoothing(w: number): void {
    this.series.setSmoothing(w);
    this.schedule();
  }

  private schedule(): void {
    if (this.pending) return;
    this.pending = true;
    requestAnimationFrame(() => {
      this.pending = false;
      this.setDataCalls += 1;
      this.plot.setData(this.series.data() as uPlot.AlignedData);
    });
  }

  /** Non-null raw points of a run (the test hook). */
  points(run?: string): number {
    let n = 0;
    this.series.infos.forEach((info, c) => {
      if (run === undefined || info.run === run) n += this.series.raw[c]!.filter((v) => v !== null).length;
    });
    return n;
  }
}

const DEPTH_COLORS = ["#5ec8e5", "#f2a541", "#7bd88f", "#c792ea", "#ff7a90", "#e5c07b"];

/** The paper's Fig. 4 from a `neckhead bench train` JSON: val RMSE per fine-tuning epoch, by depth × pretraining. */
export class Fig4Chart {
  private plot: uPlot | null = null;
  curves = 0;

  constructor(readonly el: HTMLElement) {
    watchSize(el, () => this.plot, 280);
  }

  load(json: unknown): string {
    const { labels, curves, data } = fig4Data(json);
    const depths = [...new Set(curves.map((c) => c.depth ?? 0))].sort((a, b) => a - b);
    const opts = baseOpts(this.el, 280, "fine-tuning epoch", "val RMSE");
    opts.series = [{ label: "epoch" }, ...curves.map((c, i) => {
      const color = c.arch === "shallow" ? "#c3cad4" : DEPTH_COLORS[depths.indexOf(c.depth ?? 0) % DEPTH_COLORS.length]!;
      const test = (c as { test_rmse?: number }).test_rmse;
      return { label: `${labels[i]}${typeof test === "number" ? ` (test ${fmtNumber(test, 3)})` : ""}`, stroke: color,
        width: c.pretrained ? 2.25 : 1.5, dash: c.pretrained || c.arch === "shallow" ? undefined : [6, 4],
        spanGaps: true, points: { show: true, size: 4 },
        value: (_u: uPlot, v: number | null) => (v == null ? "–" : fmtNumber(v, 4)) } satisfies uPlot.Series;
    })];
    this.plot?.destroy();
    this.plot = new uPlot(opts, data as uPlot.AlignedData, this.el);
    this.curves = curves.length;
    return `${curves.length} curves, ${data[0].length} epochs: solid = pretrained, dashed = no pretraining`;
  }
}

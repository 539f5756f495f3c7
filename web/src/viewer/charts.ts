// Live charts of head error and gaze error over the last ~20 s of simulated time (uPlot).
import uPlot from "uplot";
import "uplot/dist/uPlot.min.css";

export const WINDOW_S = 20;

export class ErrorCharts {
  private readonly t: number[] = [];
  private readonly head: number[] = [];
  private readonly gaze: number[] = [];
  private plot: uPlot;
  private lastDraw = 0;

  constructor(readonly el: HTMLElement) {
    const opts: uPlot.Options = {
      width: Math.max(200, el.clientWidth),
      height: 150,
      legend: { show: true, live: false },
      cursor: { show: false },
      scales: { x: { time: false }, y: { range: (_u, _min, max) => [0, Math.max(5, Math.ceil((max || 0) * 1.15))] } },
      axes: [
        { stroke: "#aab3c2", grid: { stroke: "#2f3642", width: 1 }, ticks: { stroke: "#2f3642" }, size: 28,
          incrs: [1, 2, 5, 10, 20, 60], values: (_u, vals) => vals.map((v) => `${v.toFixed(0)} s`) },
        { stroke: "#aab3c2", grid: { stroke: "#2f3642", width: 1 }, ticks: { stroke: "#2f3642" }, size: 40,
          incrs: [1, 2, 5, 10, 20, 45, 90], values: (_u, vals) => vals.map((v) => `${v.toFixed(0)}°`) },
      ],
      series: [
        {},
        { label: "head error", stroke: "#f2a541", width: 2, value: (_u, v) => (v == null ? "–" : `${v.toFixed(1)}°`) },
        { label: "gaze error", stroke: "#5ec8e5", width: 2, value: (_u, v) => (v == null ? "–" : `${v.toFixed(1)}°`) },
      ],
    };
    this.plot = new uPlot(opts, [[], [], []], el);
    new ResizeObserver(() => this.plot.setSize({ width: Math.max(200, el.clientWidth), height: 150 })).observe(el);
  }

  push(simTime: number, headErr: number, gazeErr: number): void {
    const last = this.t[this.t.length - 1];
    if (last !== undefined && simTime < last) this.clear(); // a reset: time went back
    this.t.push(simTime);
    this.head.push(headErr);
    this.gaze.push(gazeErr);
    let drop = 0;
    while (drop < this.t.length && this.t[drop]! < simTime - WINDOW_S) drop++;
    if (drop > 0) {
      this.t.splice(0, drop);
      this.head.splice(0, drop);
      this.gaze.splice(0, drop);
    }
    const now = performance.now();
    if (now - this.lastDraw > 250) {
      this.lastDraw = now;
      this.plot.setData([this.t, this.head, this.gaze]);
    }
  }

  clear(): void {
    this.t.length = this.head.length = this.gaze.length = 0;
  }
}

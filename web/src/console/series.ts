// Loss curves as uPlot aligned data, append-only: one shared x (epoch ordinal within a run, 1..N) and one column
// per series (a run's pretraining layer k, fine-tuning train, fine-tuning val). A new point is pushed onto the
// existing arrays (never a rebuilt history); the smoothed column is extended with one incremental EMA step.

export type Point = number | null;

/** A value a log-scale axis can draw: finite and > 0, else null (a gap). */
export function logSafe(v: unknown): number | null {
  return typeof v === "number" && Number.isFinite(v) && v > 0 ? v : null;
}

/** Exponential moving average, debiased like TensorBoard's smoothing: weight 0 = raw, 0.99 = very smooth.
 *  Nulls (gaps) pass through without advancing the state. */
export class Ema {
  private acc = 0;
  private n = 0;
  constructor(readonly weight: number) {
    if (!(weight >= 0 && weight < 1)) throw new RangeError(`EMA weight must be in [0, 1), got ${weight}`);
  }

  next(v: Point): Point {
    if (v === null || !Number.isFinite(v)) return null;
    this.n += 1;
    this.acc = this.weight * this.acc + (1 - this.weight) * v;
    return this.acc / (1 - this.weight ** this.n);
  }
}

export function ema(values: readonly Point[], weight: number): Point[] {
  const e = new Ema(weight);
  return values.map((v) => e.next(v));
}

/** Smoothing in the log domain suits loss curves that fall by decades: EMA of log10, shown back as 10^x. */
export class LogEma {
  private readonly inner: Ema;
  constructor(readonly weight: number) { this.inner = new Ema(weight); }
  next(v: Point): Point {
    const safe = logSafe(v);
    if (this.weight === 0) return safe; // exactly the raw value (no log10 round trip)
    const s = this.inner.next(safe === null ? null : Math.log10(safe));
    return s === null ? null : 10 ** s;
  }
}

export interface SeriesInfo {
  key: string;
  run: string;
  label: string;
  kind: "pretrain" | "train" | "val";
  layer?: number;
}

/** An epoch event (`event: epoch` of progress.jsonl / the SSE `train` stream) as series values. */
export function epochPoints(e: Record<string, unknown>): { info: Omit<SeriesInfo, "key" | "run">; value: Point }[] {
  const phase = e.phase;
  if (phase === "pretrain") {
    const layer = typeof e.layer === "number" ? e.layer : 1;
    return [{ info: { label: `pretrain L${layer}`, kind: "pretrain", layer }, value: logSafe(e.loss) }];
  }
  if (phase === "finetune") {
    return [
      { info: { label: "fine-tune train", kind: "train" }, value: logSafe(e.loss) },
      { info: { label: "fine-tune val", kind: "val" }, value: logSafe(e.val_mse) },
    ];
  }
  return [];
}

/** Aligned, append-only columns. `xs` is shared; every column has xs.length entries. */
export class AlignedSeries {
  readonly xs: number[] = [];
  readonly raw: Point[][] = [];
  readonly shown: Point[][] = [];
  readonly infos: SeriesInfo[] = [];
  private emas: LogEma[] = [];
  private lastX: number[] = [];
  private readonly index = new Map<string, number>();

  constructor(private weight = 0) {}

  get smoothing(): number { return this.weight; }

  /** The column of `key`, added (filled with gaps) when new; `added` tells the caller to add a uPlot series. */
  ensure(info: SeriesInfo): { col: number; added: boolean } {
    const known = this.index.get(info.key);
    if (known !== undefined) return { col: known, added: false };
    const col = this.infos.length;
    this.index.set(info.key, col);
    this.infos.push(info);
    this.raw.push(this.xs.map(() => null));
    this.shown.push(this.xs.map(() => null));
    this.emas.push(new LogEma(this.weight));
    this.lastX.push(0);
    return { col, added: true };
  }

  /** Sets the value of `key` at x (1-based ordinal). Appends x positions as needed (gaps in other columns).
   *  In order (x after the column's last point) it is one EMA step; out of order the column is re-smoothed. */
  append(info: SeriesInfo, x: number, value: Point): { col: number; added: boolean; grew: number } {
    const { col, added } = this.ensure(info);
    let grew = 0;
    while (this.xs.length < x) {
      this.xs.push(this.xs.length + 1);
      for (let c = 0; c < this.raw.length; c++) {
        this.raw[c]!.push(null);
        this.shown[c]!.push(null);
      }
      grew += 1;
    }
    const raw = this.raw[col]!;
    raw[x - 1] = value;
    if (x > this.lastX[col]!) {
      this.lastX[col] = x;
      this.shown[col]![x - 1] = this.emas[col]!.next(value);
    } else {
      this.resmooth(col);
    }
    return { col, added, grew };
  }

  setSmoothing(weight: number): void {
    this.weight = weight;
    for (let c = 0; c < this.raw.length; c++) this.resmooth(c);
  }

  private resmooth(col: number): void {
    const e = new LogEma(this.weight);
    const raw = this.raw[col]!;
    const shown = this.shown[col]!;
    for (let i = 0; i < raw.length; i++) shown[i] = e.next(raw[i]!);
    this.emas[col] = e;
  }

  /** uPlot's AlignedData: the same arrays every time (appends mutate them). */
  data(): [number[], ...Point[][]] {
    return [this.xs, ...this.shown];
  }

  /** Drops every column of `run` (unchecked for comparison); returns the removed column numbers, descending. */
  removeRun(run: string): number[] {
    const gone: number[] = [];
    for (let c = this.infos.length - 1; c >= 0; c--) {
      if (this.infos[c]!.run === run) gone.push(c);
    }
    for (const c of gone) {
      this.infos.splice(c, 1);
      this.raw.splice(c, 1);
      this.shown.splice(c, 1);
      this.emas.splice(c, 1);
      this.lastX.splice(c, 1);
    }
    this.index.clear();
    this.infos.forEach((info, c) => this.index.set(info.key, c));
    return gone;
  }
}

/** Epoch ordinals per run, each event counted once (history and push may bring the same one: session + seq). */
export class RunCursor {
  private readonly seen = new Set<string>();
  count = 0;
  accept(e: Record<string, unknown>): number | null {
    const id = typeof e.session === "string" && typeof e.seq === "number" ? `${e.session}:${e.seq}` : null;
    if (id !== null) {
      if (this.seen.has(id)) return null;
      this.seen.add(id);
    }
    this.count += 1;
    return this.count;
  }
}

/** Fig. 4 of the paper from a `neckhead bench train` JSON (its `fig4` section): validation RMSE per fine-tuning
 *  epoch for every (depth, pretraining) pair. Returns aligned data and labels, or throws naming what is missing. */
export interface Fig4Curve { label: string; depth?: number; pretrained?: boolean; arch?: string; val_rmse_per_epoch: number[] }

export function fig4Data(json: unknown): { labels: string[]; curves: Fig4Curve[]; data: [number[], ...Point[][]] } {
  const root = (json && typeof json === "object" ? json : {}) as Record<string, unknown>;
  const fig4 = (root.fig4 ?? root) as Record<string, unknown>;
  const curves = fig4.curves;
  if (!Array.isArray(curves) || curves.length === 0) {
    throw new Error("no fig4.curves in this file: it must be the JSON of `neckhead bench train` with its fig4 section");
  }
  const ok: Fig4Curve[] = [];
  for (const c of curves) {
    if (c && typeof c === "object" && Array.isArray((c as Fig4Curve).val_rmse_per_epoch)) ok.push(c as Fig4Curve);
  }
  if (ok.length === 0) throw new Error("fig4.curves has no val_rmse_per_epoch arrays");
  const n = Math.max(...ok.map((c) => c.val_rmse_per_epoch.length));
  const xs = Array.from({ length: n }, (_, i) => i + 1);
  const cols = ok.map((c) => xs.map((_, i) => logSafe(c.val_rmse_per_epoch[i])));
  return { labels: ok.map((c) => String(c.label ?? "?")), curves: ok, data: [xs, ...cols] };
}

// The console's pure parts: EMA, log-scale data, append-only series, problem+json -> form field, shard map.
import { describe, expect, it } from "vitest";
import { consolePrefix, fieldFor, toProblem, viewerLink, absoluteInference } from "../src/console/api";
import { AlignedSeries, ema, Ema, epochPoints, fig4Data, LogEma, logSafe, RunCursor } from "../src/console/series";
import { countStates, jobProgress, mergeShardIds, shardStates } from "../src/console/shards";

describe("EMA", () => {
  it("weight 0 is the raw series", () => {
    expect(ema([3, 1, 4, 1, 5], 0)).toEqual([3, 1, 4, 1, 5]);
  });
  it("is debiased: a constant series stays constant from the first point", () => {
    for (const v of ema([2, 2, 2, 2], 0.9)) expect(v).toBeCloseTo(2, 12);
  });
  it("follows the recurrence s = w s + (1 - w) x, divided by 1 - w^n", () => {
    const w = 0.6;
    const out = ema([1, 3], w);
    expect(out[0]).toBeCloseTo(1, 12);
    expect(out[1]).toBeCloseTo((w * 0.4 * 1 + 0.4 * 3) / (1 - w * w), 12);
  });
  it("passes gaps through without advancing", () => {
    expect(ema([1, null, 1], 0.5)).toEqual([1, null, 1]);
  });
  it("refuses a weight outside [0, 1)", () => {
    expect(() => new Ema(1)).toThrow(RangeError);
    expect(() => new Ema(-0.1)).toThrow(RangeError);
  });
  it("smooths in the log domain for loss curves (geometric mean of a decade step)", () => {
    const e = new LogEma(0.5);
    e.next(1);
    expect(e.next(100)).toBeCloseTo(10 ** ((0.25 * 0 + 0.5 * 2) / 0.75), 9);
  });
});

describe("log-scale data prep", () => {
  it("keeps finite positive numbers only", () => {
    expect([1e-6, 0, -1, NaN, Infinity, "1", null, undefined].map(logSafe)).toEqual(
      [1e-6, null, null, null, null, null, null, null]);
  });
  it("turns epoch events into series points per phase", () => {
    expect(epochPoints({ phase: "pretrain", layer: 2, loss: 0.5 })).toEqual(
      [{ info: { label: "pretrain L2", kind: "pretrain", layer: 2 }, value: 0.5 }]);
    const ft = epochPoints({ phase: "finetune", loss: 0.02, val_mse: 0 });
    expect(ft.map((p) => [p.info.kind, p.value])).toEqual([["train", 0.02], ["val", null]]);
    expect(epochPoints({ phase: "evaluate" })).toEqual([]);
  });
  it("reads the fig4 section of a bench train JSON", () => {
    const out = fig4Data({ fig4: { config: {}, curves: [
      { label: "3x100 pretrained", depth: 3, pretrained: true, val_rmse_per_epoch: [0.3, 0.2, 0.1] },
      { label: "3x100 no pretraining", depth: 3, pretrained: false, val_rmse_per_epoch: [0.4, 0] }] } });
    expect(out.labels).toEqual(["3x100 pretrained", "3x100 no pretraining"]);
    expect(out.data).toEqual([[1, 2, 3], [0.3, 0.2, 0.1], [0.4, null, null]]);
    expect(() => fig4Data({ train: {} })).toThrow(/fig4/);
  });
});

describe("append-only series", () => {
  const info = (run: string, label: string, kind: "pretrain" | "train" | "val" = "val") =>
    ({ key: `${run}|${label}`, run, label, kind });

  it("appends onto the same arrays, leaving earlier points untouched", () => {
    const s = new AlignedSeries(0);
    s.append(info("a", "val"), 1, 0.5);
    const [xs, col] = s.data();
    const before = [...col!];
    s.append(info("a", "val"), 2, 0.25);
    const [xs2, col2] = s.data();
    expect(xs2).toBe(xs);
    expect(col2).toBe(col);
    expect(xs2).toEqual([1, 2]);
    expect(col2!.slice(0, 1)).toEqual(before);
    expect(col2).toEqual([0.5, 0.25]);
  });
  it("aligns runs of different lengths with gaps, and reports new columns once", () => {
    const s = new AlignedSeries(0);
    expect(s.append(info("a", "val"), 1, 1).added).toBe(true);
    expect(s.append(info("a", "val"), 2, 2).added).toBe(false);
    expect(s.append(info("b", "val"), 1, 3).added).toBe(true);
    s.append(info("a", "val"), 3, 4);
    expect(s.data()).toEqual([[1, 2, 3], [1, 2, 4], [3, null, null]]);
  });
  it("smooths incrementally, equal to smoothing the whole column again", () => {
    const s = new AlignedSeries(0.7);
    const values = [1, 0.5, 0.4, 0.2, 0.25, 0.1];
    values.forEach((v, i) => s.append(info("a", "val"), i + 1, v));
    const incremental = [...s.shown[0]!];
    s.setSmoothing(0.7);
    s.shown[0]!.forEach((v, i) => expect(v).toBeCloseTo(incremental[i]!, 12));
    s.setSmoothing(0);
    expect(s.shown[0]).toEqual(values);
  });
  it("drops a run's columns and keeps the others' keys", () => {
    const s = new AlignedSeries(0);
    s.append(info("a", "train", "train"), 1, 1);
    s.append(info("b", "val"), 1, 2);
    s.append(info("a", "val"), 1, 3);
    expect(s.removeRun("a")).toEqual([2, 0]);
    expect(s.infos.map((i) => i.key)).toEqual(["b|val"]);
    expect(s.append(info("b", "val"), 2, 5).col).toBe(0);
    expect(s.data()).toEqual([[1, 2], [2, 5]]);
  });
  it("counts each epoch event once (history and push may both bring it)", () => {
    const c = new RunCursor();
    expect(c.accept({ session: "s", seq: 3 })).toBe(1);
    expect(c.accept({ session: "s", seq: 3 })).toBeNull();
    expect(c.accept({ session: "s", seq: 4 })).toBe(2);
    expect(c.accept({ session: "t", seq: 0 })).toBe(3); // resumed by another worker: a new session
  });
});

describe("problem+json -> form field", () => {
  const runFields = ["id", "data", "arch", "preset", "hidden", "pairs_per_epoch", "register.name", "extra_config"];
  it("maps the console's field names onto the form's inputs", () => {
    expect(fieldFor("id", runFields)).toBe("id");
    expect(fieldFor("config.arch", runFields)).toBe("arch");
    expect(fieldFor("config.hidden.0", runFields)).toBe("hidden");
    expect(fieldFor("register.name", runFields)).toBe("register.name");
    expect(fieldFor("model.mjcf", ["name", "grid", "model"])).toBe("model");
    expect(fieldFor("config.optimizer", runFields)).toBeNull();
    expect(fieldFor(undefined, runFields)).toBeNull();
  });
  it("reads a problem body, or falls back to the status", () => {
    const p = toProblem(422, { type: "about:blank", title: "Unprocessable Content", status: 422,
      detail: "unknown grid 'huge'", instance: "/v1/jobs", field: "grid" }, "x");
    expect(p).toEqual({ status: 422, title: "Unprocessable Content", detail: "unknown grid 'huge'", field: "grid",
      instance: "/v1/jobs" });
    expect(toProblem(502, "<html>bad gateway</html>", "fallback")).toEqual({ status: 502, detail: "<html>bad gateway</html>" });
    expect(toProblem(500, null, "POST /v1/runs: 500")).toEqual({ status: 500, detail: "POST /v1/runs: 500" });
  });
});

describe("URLs", () => {
  it("uses ?api= or the prefix the page is served under", () => {
    expect(consolePrefix("?api=/api/console/", "/console")).toBe("/api/console");
    expect(consolePrefix("", "/console")).toBe("");
    expect(consolePrefix("", "/console/")).toBe("");
    expect(consolePrefix("", "/x/y/console/index.html")).toBe("/x/y");
    expect(consolePrefix("", "/")).toBe("");
  });
  it("opens the viewer on a model through the console's inference URL", () => {
    expect(viewerLink("http://127.0.0.1:8000/", "sda-tiny", "", "")).toBe(
      "/?controller=http%3A%2F%2F127.0.0.1%3A8000%2Fsda-tiny");
    expect(viewerLink(absoluteInference("/api/inference", "http://stack:9000/console"), "m", "?api=/api/console",
      "/api/console")).toBe("/?api=%2Fapi%2Fsim&controller=http%3A%2F%2Fstack%3A9000%2Fapi%2Finference%2Fm");
    expect(viewerLink("http://h:1", "m", "?viewer=http://v:8100/?fps=20", "")).toBe(
      "http://v:8100/?fps=20&controller=http%3A%2F%2Fh%3A1%2Fm");
  });
});

describe("shard map", () => {
  it("puts dead shards at their ids, then done, running and queued in id order", () => {
    const states = shardStates({ shards: 8, shards_committed: 3, dead_letters: [{ shard_id: 1, reason: "timeout" }],
      farm: { shards_done: 3, running: 2 } });
    expect(states).toEqual(["done", "dead", "done", "done", "running", "running", "queued", "queued"]);
    expect(countStates(states)).toEqual({ done: 3, running: 2, dead: 1, queued: 2 });
  });
  it("without the farm's figures (broker down) uses what storage committed", () => {
    expect(shardStates({ shards: 3, shards_committed: 1, farm: null })).toEqual(["done", "queued", "queued"]);
  });
  it("never marks more than there are, and ignores dead ids out of range", () => {
    expect(shardStates({ shards: 2, shards_committed: 5, dead_letters: [{ shard_id: 9 }], farm: { running: 3 } }))
      .toEqual(["done", "done"]);
    expect(shardStates({ shards: 0 })).toEqual([]);
  });
  it("with the listed ids draws each cell at its id, out of order too", () => {
    const states = shardStates({ shards: 6, shards_committed: 3, farm: { shards_done: 3, running: 1 },
      shard_ids: { done: [5, 0, 3], running: [2], dead: [4] } });
    expect(states).toEqual(["done", "queued", "running", "done", "dead", "done"]);
  });
  it("a committed shard wins over its older dead letter; ids out of range are ignored", () => {
    expect(shardStates({ shards: 3, shards_committed: 1, shard_ids: { done: [1, 7], dead: [1, -2], running: [1] } }))
      .toEqual(["queued", "done", "queued"]);
  });
  it("pushed counts ahead of the ids fill the lowest queued cells until the ids arrive", () => {
    const states = shardStates({ shards: 5, farm: { shards_done: 3 }, shard_ids: { done: [4], dead: [0], running: [] } });
    expect(states).toEqual(["dead", "done", "done", "queued", "done"]);
  });
  it("merging pushed ids: done and dead only grow, running is the farm's current set", () => {
    const merged = mergeShardIds({ done: [0, 1], dead: [3], running: [2] }, { done: [2, 3], running: [4], dead: [] });
    expect(merged).toEqual({ done: [0, 1, 2, 3], dead: [], running: [4] });
    expect(mergeShardIds({ done: [1] }, null)).toEqual({ done: [1] });
  });
  it("progress: poses committed over poses, 100 % once the manifest is complete", () => {
    expect(jobProgress({ poses: 1089, poses_committed: 99 })).toBeCloseTo(99 / 1089);
    expect(jobProgress({ poses: 1089, poses_committed: 99, farm: { poses_done: 500 } })).toBeCloseTo(500 / 1089);
    expect(jobProgress({ poses: 1089, poses_committed: 1000, manifest_status: "complete" })).toBe(1);
    expect(jobProgress({ shards: 4, shards_committed: 1 })).toBe(0.25);
  });
});

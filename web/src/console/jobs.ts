// Jobs: one card per datagen job: progress bar, poses/s, ETA, workers alive, the shard map, dead letters.
import type { ConsoleApi } from "./api";
import { checkName, FormView, type Errors } from "./forms";
import { fmtDuration, fmtPercent, fmtRate, h } from "./format";
import { countStates, jobProgress, mergeShardIds, shardStates, type JobFigures, type ShardIds } from "./shards";

export interface Job extends JobFigures {
  id: string;
  job_id?: string;
  grid?: string | null;
  poses?: number | null;
  poses_committed?: number | null;
  manifest_status?: string | null;
  detail?: boolean; // false: from the list (dead letters by id only); the detail brings their reasons
  process?: { state?: string; returncode?: number | null; log?: string } | null;
  farm?: (JobFigures["farm"] & { state?: string; poses_done?: number; poses_per_s?: number | null;
    eta_s?: number | null; workers_alive?: number | null }) | null;
}

export interface JobEvent {
  id: string; manifest_status?: string | null; state?: string | null; shards_done?: number; shards_dead?: number;
  running?: number; queued?: string | number | null; poses_done?: number; poses_per_s?: string | number | null;
  eta_s?: string | number | null; workers_alive?: string | number | null; shard_ids?: ShardIds | null;
}

function num(v: unknown): number | null {
  const n = typeof v === "string" ? (v === "" ? NaN : Number(v)) : typeof v === "number" ? v : NaN;
  return Number.isFinite(n) ? n : null;
}

export class JobsView {
  readonly jobs = new Map<string, Job>();
  private readonly cards = new Map<string, HTMLElement>();
  private readonly samples = new Map<string, [number, number][]>(); // (s, poses done) of the last pushes
  private readonly form: FormView;
  onDatasets: (ids: string[]) => void = () => undefined;

  constructor(private readonly api: ConsoleApi, private readonly root: HTMLElement, form: HTMLFormElement,
              private readonly toast: (text: string, kind?: string) => void,
              private readonly unauthorized: (text: string) => void) {
    this.form = new FormView(form);
    const grid = form.elements.namedItem("grid") as HTMLSelectElement;
    const inline = form.querySelector<HTMLElement>('[data-field="grid_inline"]')!;
    grid.addEventListener("change", () => { inline.hidden = grid.value !== "inline"; });
    this.form.bind(() => this.check(), () => this.start());
  }

  private body(): Record<string, unknown> {
    const f = this.form;
    const grid = f.value("grid") === "inline" ? f.value("grid_inline") : f.value("grid");
    const body: Record<string, unknown> = { name: f.value("name"), grid };
    if (f.value("model.mjcf") || f.value("model.head_body") || f.value("model.base_body")) {
      body.model = { mjcf: f.value("model.mjcf"), head_body: f.value("model.head_body"),
        base_body: f.value("model.base_body") };
    }
    return body;
  }

  private check(): Errors {
    const f = this.form;
    const e: Errors = {};
    const name = checkName(f.value("name"), "dataset name");
    if (name) e.name = name;
    if (f.value("grid") === "inline" && !/^[a-z_]+=/.test(f.value("grid_inline"))) {
      e.grid_inline = "an inline grid: head=A:B:S,shoulders=A:B:S,shard=K";
    }
    const m = ["model.mjcf", "model.head_body", "model.base_body"];
    if (m.some((k) => f.value(k)) && !m.every((k) => f.value(k))) {
      for (const k of m) if (!f.value(k)) e[k] = "needed with a third-party model (or leave all three empty)";
    }
    return e;
  }

  private async start(): Promise<void> {
    const body = this.body();
    try {
      const out = await this.api.post<{ id: string; shards: number; poses: number; grid: string }>("/v1/jobs", body);
      this.toast(`job ${out.id} started: ${out.shards} shards, ${out.poses.toLocaleString()} poses (${out.grid})`, "ok");
      this.upsert({ id: out.id, shards: out.shards, poses: out.poses, grid: out.grid, manifest_status: null,
        shards_committed: 0, poses_committed: 0, process: { state: "starting" } });
      this.form.form.reset();
      this.form.form.querySelector<HTMLElement>('[data-field="grid_inline"]')!.hidden = true;
      void this.refreshOne(out.id);
    } catch (exc) {
      this.form.showProblem(exc, this.unauthorized);
      if (body.grid === this.form.value("grid_inline")) {
        // the server names `grid`; with an inline grid the input is the inline one
        const p = this.form.form.querySelector('[data-field="grid"] .field-error');
        if (p && !(p as HTMLElement).hidden) {
          this.form.showOne("grid_inline", p.textContent ?? "");
        }
      }
      throw exc;
    }
  }

  async refresh(): Promise<void> {
    const out = await this.api.get<{ jobs: Job[] }>("/v1/jobs");
    for (const job of out.jobs) {
      this.upsert(job);
      if (job.detail === false && (job.dead_letters ?? []).length) void this.refreshOne(job.id); // their reasons
    }
  }

  async refreshOne(id: string): Promise<void> {
    try {
      this.upsert(await this.api.get<Job>(`/v1/jobs/${encodeURIComponent(id)}`));
    } catch { /* the next event or poll brings it */ }
  }

  /** A pushed `job` event: the farm's live figures; a change of dead shards or of the manifest refetches it. */
  apply(ev: JobEvent): void {
    const job = this.jobs.get(ev.id);
    if (!job) { void this.refreshOne(ev.id); return; }
    const farm = { ...(job.farm ?? {}) };
    const deadBefore = farm.shards_dead ?? 0;
    farm.state = ev.state ?? farm.state;
    if (ev.shards_done !== undefined) farm.shards_done = ev.shards_done;
    if (ev.shards_dead !== undefined) farm.shards_dead = ev.shards_dead;
    if (ev.running !== undefined) farm.running = ev.running;
    farm.queued = num(ev.queued) ?? farm.queued;
    if (ev.poses_done !== undefined) {
      farm.poses_done = ev.poses_done;
      const s = this.samples.get(ev.id) ?? [];
      s.push([performance.now() / 1000, ev.poses_done]);
      if (s.length > 20) s.shift();
      this.samples.set(ev.id, s);
    }
    farm.poses_per_s = num(ev.poses_per_s);
    farm.eta_s = num(ev.eta_s);
    farm.workers_alive = num(ev.workers_alive) ?? farm.workers_alive;
    const statusChanged = ev.manifest_status !== undefined && ev.manifest_status !== job.manifest_status;
    const next: Job = { ...job, farm, shards_committed: Math.max(job.shards_committed ?? 0, farm.shards_done ?? 0),
      manifest_status: ev.manifest_status ?? job.manifest_status, shard_ids: mergeShardIds(job.shard_ids, ev.shard_ids) };
    this.upsert(next);
    if (statusChanged || (farm.shards_dead ?? 0) !== deadBefore) void this.refreshOne(ev.id);
  }

  upsert(job: Job): void {
    const prev = this.jobs.get(job.id);
    const known = prev?.dead_letters ?? [];
    const deadLetters = job.detail === false // the list's dead letters carry no reason: keep the ones fetched
      ? (job.dead_letters ?? []).map((d) => known.find((k) => k.shard_id === d.shard_id) ?? d) : job.dead_letters;
    const merged: Job = { ...prev, ...job, shards: job.shards ?? prev?.shards, poses: job.poses ?? prev?.poses,
      dead_letters: deadLetters };
    this.jobs.set(job.id, merged);
    const card = this.render(merged);
    const old = this.cards.get(job.id);
    if (old) old.replaceWith(card);
    else this.root.prepend(card);
    this.cards.set(job.id, card);
    this.root.querySelector(".empty")?.remove();
    this.onDatasets([...this.jobs.values()].filter((j) => j.manifest_status === "complete").map((j) => j.id));
  }

  showEmpty(): void {
    if (!this.jobs.size && !this.root.querySelector(".empty")) {
      this.root.append(h("div", { class: "empty", text: "No datagen jobs yet. Start one with the form: the tiny grid takes about a minute." }));
    }
  }

  private stateOf(job: Job): string {
    if (job.manifest_status === "complete") return "complete";
    const proc = job.process as { state?: string; exit_code?: number | null } | null | undefined;
    if (proc?.state === "starting" || (!job.manifest_status && proc?.state === "running")) return "starting";
    if (proc?.state === "running" || (job.farm?.running ?? 0) > 0) return "running";
    if (proc?.state === "exited" && proc.exit_code) return "failed";
    const farm = job.farm?.state;
    return farm && farm !== "idle" ? farm : job.manifest_status ?? "idle";
  }

  /** poses/s and ETA: the coordinator's figures, else estimated here from the pushed poses_done over time. */
  private rateOf(job: Job): { rate: number | null; eta: number | null; estimated: boolean } {
    const farm = job.farm ?? {};
    if (typeof farm.poses_per_s === "number" && farm.poses_per_s > 0) {
      return { rate: farm.poses_per_s, eta: farm.eta_s ?? null, estimated: false };
    }
    const s = this.samples.get(job.id);
    if (!s || s.length < 2) return { rate: null, eta: null, estimated: true };
    const [t0, p0] = s[0]!;
    const [t1, p1] = s[s.length - 1]!;
    if (t1 - t0 < 1.5 || p1 <= p0) return { rate: null, eta: null, estimated: true };
    const rate = (p1 - p0) / (t1 - t0);
    return { rate, eta: Math.max(0, ((job.poses ?? 0) - p1) / rate), estimated: true };
  }

  private render(job: Job): HTMLElement {
    const frac = jobProgress(job);
    const state = this.stateOf(job);
    const states = shardStates(job);
    const counts = countStates(states);
    const farm = job.farm ?? {};
    const done = Math.max(job.poses_committed ?? 0, farm.poses_done ?? 0);
    const complete = state === "complete";
    const bar = h("div", { class: `bar${complete ? " complete" : ""}`, role: "progressbar", "aria-valuemin": "0",
      "aria-valuemax": "100", "aria-valuenow": String(Math.floor(frac * 100)), "aria-label": `${job.id} progress` },
    h("div", { class: "fill" }), h("div", { class: "label", text: fmtPercent(frac) }));
    (bar.firstChild as HTMLElement).style.width = `${(frac * 100).toFixed(1)}%`;
    const map = h("div", { class: "shardmap", "aria-label": "shard map" },
      ...states.map((s, i) => h("span", { class: `shard ${s}`, title: `shard ${i}: ${s}`, "data-state": s })));
    const fig = (label: string, value: string, cls = "") => h("span", { class: cls }, `${label} `, h("b", { text: value }));
    const { rate, eta, estimated } = this.rateOf(job);
    const resume = !complete && job.manifest_status && state !== "running" && state !== "starting"
      ? h("button", { class: "small", title: "start a coordinator that continues this job" }, "Resume") : null;
    resume?.addEventListener("click", () => {
      this.api.post(`/v1/jobs/${encodeURIComponent(job.id)}/resume`).then(
        () => { this.toast(`job ${job.id} resumed`, "ok"); void this.refreshOne(job.id); },
        (exc: unknown) => { this.toast(`resume ${job.id}: ${(exc as Error).message}`, "error"); });
    });
    const dead = job.dead_letters ?? [];
    return h("article", { class: "card job", "data-job": job.id },
      h("div", { class: "card-head" }, h("span", { class: "name", text: job.id }),
        h("span", { class: "muted", text: job.grid ? `grid ${job.grid}` : "" }),
        h("span", { class: "right" }, resume, h("span", { class: `state ${state}`, text: state }))),
      bar,
      h("div", { class: "figures" },
        fig("poses", `${done.toLocaleString()} / ${(job.poses ?? 0).toLocaleString()}`, "poses"),
        fig("shards", `${counts.done} / ${states.length}`, "shards"),
        fig("rate", complete || rate === null ? "–" : `${estimated ? "≈ " : ""}${fmtRate(rate, "poses/s")}`, "rate"),
        fig("ETA", complete ? "done" : eta === null ? "–" : `${estimated ? "≈ " : ""}${fmtDuration(eta)}`, "eta"),
        fig("workers alive", farm.workers_alive == null ? "–" : String(farm.workers_alive), "workers")),
      map,
      h("div", { class: "legend" },
        ...(["done", "running", "dead", "queued"] as const).map((s) =>
          h("span", {}, h("i", { class: `shard ${s}` }), `${s} ${counts[s]}`))),
      dead.length ? h("ul", { class: "dead-letters", "aria-label": "dead letters" },
        ...dead.map((d) => h("li", {}, h("b", { text: `shard ${d.shard_id}` }),
          ` — ${d.reason ?? "dead"}${d.attempts ? ` after ${d.attempts} attempt(s)` : ""}${d.error ? `: ${d.error}` : ""}`)))
        : null);
  }
}

// Runs: the table (tick to overlay), the submit form, live loss curves from the pushed epoch events.
import type { ConsoleApi } from "./api";
import { LossChart, RUN_COLORS } from "./charts";
import { checkName, type Errors, floatField, FormView, intField, jsonObjectField, layersField } from "./forms";
import { fmtDuration, fmtNumber, fmtRate, h } from "./format";
import { epochPoints, RunCursor } from "./series";

type Ev = Record<string, unknown>;

export interface Run {
  id: string;
  status?: string | null;
  phase?: string | null;
  attempts?: number | null;
  error?: string | null;
  registered?: unknown;
  cancel_requested?: boolean;
  test_rmse?: number | null;
  last_event?: Ev | null;
  epochs?: number;
}

const LIVE = new Set(["queued", "running", "retrying", "starting"]);

export class RunsView {
  readonly runs = new Map<string, Run>();
  readonly chart: LossChart;
  readonly selected = new Set<string>();
  readonly historyFetches: Record<string, number> = {};
  private readonly cursors = new Map<string, RunCursor>();
  private readonly buffered = new Map<string, Ev[]>(); // epoch events that came while the history loads
  private readonly colors = new Map<string, string>();
  private readonly rows = new Map<string, HTMLTableRowElement>();
  private readonly form: FormView;
  onRegistered: () => void = () => undefined;

  constructor(private readonly api: ConsoleApi, private readonly tbody: HTMLElement, chartEl: HTMLElement,
              private readonly emptyNote: HTMLElement, form: HTMLFormElement,
              private readonly toast: (text: string, kind?: string) => void,
              private readonly unauthorized: (text: string) => void) {
    this.chart = new LossChart(chartEl);
    this.chart.colorOf = (run) => this.color(run);
    this.form = new FormView(form);
    this.form.bind(() => this.check(), () => this.submit());
  }

  private color(run: string): string {
    let c = this.colors.get(run);
    if (!c) {
      c = RUN_COLORS[this.colors.size % RUN_COLORS.length]!;
      this.colors.set(run, c);
    }
    return c;
  }

  setDatasets(ids: string[]): void {
    const select = this.form.input("data") as HTMLSelectElement;
    const current = select.value;
    const have = [...select.options].map((o) => o.value);
    if (have.length === ids.length && have.every((v, i) => v === ids[i])) return;
    select.replaceChildren(...(ids.length ? ids.map((id) => h("option", { value: id, text: id }))
      : [h("option", { value: "", text: "no complete dataset yet" })]));
    if (ids.includes(current)) select.value = current;
  }

  private body(errors: Errors): Record<string, unknown> {
    const f = this.form;
    const config: Record<string, unknown> = { ...jsonObjectField(f.value("extra_config"), errors, "extra_config") };
    config.arch = f.value("arch");
    config.preset = f.value("preset");
    const hidden = layersField(f.value("hidden"), errors, "hidden");
    if (hidden) config.hidden = hidden;
    for (const k of ["pairs_per_epoch", "batch_size", "finetune_max_epochs"]) {
      const v = intField(f.value(k), errors, k);
      if (v !== undefined) config[k] = v;
    }
    const pre = intField(f.value("pretrain_epochs_per_layer"), errors, "pretrain_epochs_per_layer", 0);
    if (pre !== undefined) config.pretrain_epochs_per_layer = pre;
    const lr = floatField(f.value("finetune_lr"), errors, "finetune_lr");
    if (lr !== undefined) config.finetune_lr = lr;
    const body: Record<string, unknown> = { id: f.value("id"), data: f.value("data"), config };
    if (f.value("register.name")) body.register = { name: f.value("register.name") };
    const rounds = intField(f.value("aggregate.rounds"), errors, "aggregate.rounds", 0);
    if (rounds) {
      const aggregate: Record<string, unknown> = { rounds };
      const per = intField(f.value("aggregate.scenarios_per_round"), errors, "aggregate.scenarios_per_round");
      if (per !== undefined) aggregate.scenarios_per_round = per;
      const len = floatField(f.value("aggregate.scenario_duration_s"), errors, "aggregate.scenario_duration_s");
      if (len !== undefined) aggregate.scenario_duration_s = len;
      body.aggregate = aggregate;
    }
    if ((f.input("resume") as HTMLInputElement).checked) body.resume = true;
    return body;
  }

  private check(): Errors {
    const e: Errors = {};
    this.body(e);
    const id = checkName(this.form.value("id"), "run id");
    if (id) e.id = id;
    if (!this.form.value("data")) e.data = "choose a complete dataset (start a datagen job first)";
    const reg = this.form.value("register.name");
    if (reg) {
      const bad = checkName(reg, "model name");
      if (bad) e["register.name"] = bad;
    }
    if (this.form.value("arch") !== "sda" && this.form.value("pretrain_epochs_per_layer") &&
        Number(this.form.value("pretrain_epochs_per_layer")) > 0) {
      e.pretrain_epochs_per_layer = "only the sda arch is pretrained";
    }
    return e;
  }

  private async submit(): Promise<void> {
    const body = this.body({});
    try {
      const record = await this.api.post<Run>("/v1/runs", body);
      this.toast(`run ${record.id} queued`, "ok");
      this.upsert({ ...record, status: record.status ?? "queued" });
      this.select(record.id, true);
      (this.form.input("id") as HTMLInputElement).value = "";
    } catch (exc) {
      this.form.showProblem(exc, this.unauthorized);
      throw exc;
    }
  }

  async refresh(): Promise<void> {
    const out = await this.api.get<{ runs: Run[] }>("/v1/runs");
    for (const run of out.runs) this.upsert(run);
    if (!this.selected.size) {
      const live = out.runs.filter((r) => LIVE.has(r.status ?? "")).map((r) => r.id);
      for (const id of live.slice(-3)) this.select(id, true);
    }
  }

  upsert(run: Partial<Run> & { id: string }): void {
    const prev = this.runs.get(run.id);
    const merged: Run = { ...prev, ...Object.fromEntries(Object.entries(run).filter(([, v]) => v !== undefined)),
      id: run.id } as Run;
    this.runs.set(run.id, merged);
    const row = this.render(merged);
    const old = this.rows.get(run.id);
    if (old) old.replaceWith(row);
    else this.tbody.prepend(row);
    this.rows.set(run.id, row);
  }

  /** A pushed `run` event (status change). */
  applyStatus(ev: Ev): void {
    const id = String(ev.id);
    const before = this.runs.get(id)?.status;
    this.upsert({ id, status: ev.status as string, attempts: ev.attempts as number, error: ev.error as string,
      registered: ev.registered, cancel_requested: ev.cancel_requested as boolean });
    if (ev.status !== before && (ev.status === "done" || ev.registered)) {
      void this.api.get<Run>(`/v1/runs/${encodeURIComponent(id)}`).then((r) => this.upsert({ id, test_rmse: r.test_rmse }))
        .catch(() => undefined);
      this.onRegistered();
    }
  }

  /** A pushed `train` event: the row's figures; an epoch of a ticked run is one appended point per series. */
  applyTrain(ev: Ev): void {
    const id = String(ev.run);
    const run = this.runs.get(id);
    const patch: Partial<Run> & { id: string } = { id, last_event: ev };
    if (typeof ev.phase === "string") patch.phase = ev.phase;
    if (ev.event === "start" && (!run || run.status === "queued")) patch.status = "running";
    if (ev.event === "epoch") patch.epochs = (run?.epochs ?? 0) + 1;
    if (ev.event === "evaluate" && typeof ev.test_rmse === "number") patch.test_rmse = ev.test_rmse;
    this.upsert(patch);
    if (ev.event !== "epoch" || !this.selected.has(id)) return;
    const buf = this.buffered.get(id);
    if (buf) buf.push(ev);
    else this.plotEpoch(id, ev);
  }

  private plotEpoch(run: string, ev: Ev): void {
    let cursor = this.cursors.get(run);
    if (!cursor) { cursor = new RunCursor(); this.cursors.set(run, cursor); }
    const x = cursor.accept(ev);
    if (x === null) return;
    for (const p of epochPoints(ev)) {
      this.chart.append({ ...p.info, run, key: `${run}|${p.info.label}` }, x, p.value);
    }
  }

  select(id: string, on: boolean): void {
    const box = this.rows.get(id)?.querySelector<HTMLInputElement>("input[type=checkbox]");
    if (box) box.checked = on;
    if (on === this.selected.has(id)) return;
    if (on) {
      this.selected.add(id);
      this.buffered.set(id, []);
      this.cursors.set(id, new RunCursor());
      this.historyFetches[id] = (this.historyFetches[id] ?? 0) + 1;
      this.api.get<{ history: Ev[] }>(`/v1/runs/${encodeURIComponent(id)}`).then((detail) => {
        if (!this.selected.has(id)) return;
        for (const ev of detail.history ?? []) this.plotEpoch(id, ev);
        const run = this.runs.get(id);
        if (run && (run.epochs ?? 0) < (detail.history?.length ?? 0)) this.upsert({ id, epochs: detail.history.length });
      }).catch((exc: unknown) => this.toast(`run ${id}: ${(exc as Error).message}`, "error")).finally(() => {
        const buf = this.buffered.get(id) ?? [];
        this.buffered.delete(id);
        if (this.selected.has(id)) for (const ev of buf) this.plotEpoch(id, ev);
      });
    } else {
      this.selected.delete(id);
      this.buffered.delete(id);
      this.cursors.delete(id);
      this.chart.removeRun(id);
    }
    this.emptyNote.hidden = this.selected.size > 0;
    const row = this.rows.get(id);
    if (row) row.replaceWith(this.renderAndKeep(id));
  }

  private renderAndKeep(id: string): HTMLTableRowElement {
    const row = this.render(this.runs.get(id)!);
    this.rows.set(id, row);
    return row;
  }

  private cancel(id: string, button: HTMLButtonElement): void {
    button.disabled = true;
    this.api.post<Run>(`/v1/runs/${encodeURIComponent(id)}/cancel`).then((r) => {
      this.toast(`run ${id}: cancel requested (it stops at its next checkpoint)`, "ok");
      this.upsert({ id, cancel_requested: true, status: r.status ?? undefined });
    }, (exc: unknown) => {
      button.disabled = false;
      const p = exc as Error & { status?: number };
      if (p.status === 401) this.unauthorized(p.message);
      this.toast(`cancel ${id}: ${p.message}`, "error");
    });
  }

  private render(run: Run): HTMLTableRowElement {
    const last = run.last_event ?? {};
    const live = LIVE.has(run.status ?? "");
    const box = h("input", { type: "checkbox", "aria-label": `compare ${run.id}` });
    box.checked = this.selected.has(run.id);
    box.addEventListener("change", () => this.select(run.id, box.checked));
    const cancel = live ? h("button", { class: "small danger", title: "stop at the next checkpoint (resumable)" },
      run.cancel_requested ? "Cancelling…" : "Cancel") : null;
    if (cancel) {
      cancel.disabled = Boolean(run.cancel_requested);
      cancel.addEventListener("click", () => this.cancel(run.id, cancel));
    }
    const swatch = h("span", { class: "swatch" });
    swatch.style.background = this.selected.has(run.id) ? this.color(run.id) : "transparent";
    const phase = run.phase ?? (typeof last.phase === "string" ? last.phase : null);
    const layer = typeof last.layer === "number" && phase === "pretrain" ? ` L${last.layer}`
      : phase === "aggregate" && typeof last.round === "number" ? ` ${last.round}/${String(last.rounds ?? "?")}` : "";
    const status = run.cancel_requested && live ? "cancelling" : (run.status ?? "unknown");
    const row = h("tr", { "data-run": run.id, title: run.error ?? "" },
      h("td", {}, box),
      h("td", {}, swatch, h("b", { text: run.id })),
      h("td", {}, h("span", { class: `state ${status}`, text: status })),
      h("td", { text: phase ? `${phase}${layer}` : "–" }),
      h("td", { class: "num epochs", text: run.epochs ? String(run.epochs) : "–" }),
      h("td", { class: "num", text: live ? fmtRate(last.samples_per_s, "/s") : "–" }),
      h("td", { class: "num", text: live ? fmtDuration(last.eta_s) : "–" }),
      h("td", { class: "num", text: fmtNumber(run.test_rmse ?? undefined) }),
      h("td", { class: "actions" }, cancel));
    return row;
  }
}

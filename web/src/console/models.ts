// Models: the registry side by side, which version the inference API serves, promote, open in the viewer.
import { absoluteInference, type ConsoleApi, ProblemError, viewerLink } from "./api";
import { fmtNumber, h } from "./format";

interface Version { version: number; arch?: string; preset?: string; created_utc?: string; dataset?: string;
  metrics?: Record<string, unknown> }
interface Model { name: string; promoted?: number | null; served?: number | null; versions?: Version[]; error?: string }
interface Models { models: Model[]; registry: string; inference: { url: string; status: string; error?: string } }

const FIRST = ["test_rmse", "test_rmse_level_shoulders", "test_rmse_tilted_shoulders", "val_mse"];
const SHORT: Record<string, string> = { test_rmse: "test RMSE", test_rmse_level_shoulders: "level sh.",
  test_rmse_tilted_shoulders: "tilted sh.", val_mse: "val MSE", test_mse: "test MSE" };
const COUNTS = /(_pairs|_n|count|epochs|_s)$/; // sizes and durations: not compared as metrics

export class ModelsView {
  last: Models | null = null;

  constructor(private readonly api: ConsoleApi, private readonly table: HTMLTableElement,
              private readonly status: HTMLElement, private readonly error: HTMLElement,
              private readonly toast: (text: string, kind?: string) => void,
              private readonly unauthorized: (text: string) => void) {}

  async refresh(): Promise<void> {
    try {
      this.last = await this.api.get<Models>("/v1/models");
      this.error.hidden = true;
      this.render(this.last);
    } catch (exc) {
      this.error.textContent = `the registry: ${(exc as Error).message}`;
      this.error.hidden = false;
    }
  }

  private metricKeys(models: Model[]): string[] {
    const keys = new Set<string>();
    for (const m of models) for (const v of m.versions ?? []) {
      for (const [k, val] of Object.entries(v.metrics ?? {})) if (typeof val === "number" && !COUNTS.test(k)) keys.add(k);
    }
    const ordered = [...FIRST.filter((k) => keys.has(k)), ...[...keys].filter((k) => !FIRST.includes(k)).sort()];
    return ordered.slice(0, 5);
  }

  private render(out: Models): void {
    const inf = out.inference;
    this.status.replaceChildren(`inference API `, h("code", { text: inf.url }), " ",
      h("span", { class: `state ${inf.status === "up" ? "done" : "failed"}`, text: inf.status }),
      `  ·  registry `, h("code", { text: out.registry }));
    const keys = this.metricKeys(out.models);
    const thead = this.table.tHead!;
    thead.replaceChildren(h("tr", {}, ...["model", "version", "arch", "preset", "dataset", "created"].map(
      (t) => h("th", { text: t })), ...keys.map((k) => h("th", { class: "num", title: k, text: SHORT[k] ?? k.replace(/_/g, " ") })),
    h("th", { text: "serving" }), h("th", {})));
    const body = this.table.tBodies[0]!;
    if (!out.models.length) {
      body.replaceChildren(h("tr", {}, h("td", { colspan: String(8 + keys.length), class: "empty",
        text: "The registry is empty: submit a run with “register as” on the Runs page." })));
      return;
    }
    const base = globalThis.location?.href ?? "http://localhost/";
    const inference = absoluteInference(inf.url, base);
    const rows: HTMLElement[] = [];
    for (const m of out.models) {
      const versions = [...(m.versions ?? [])].sort((a, b) => b.version - a.version);
      const best: Record<string, number> = {};
      for (const k of keys) {
        const vals = versions.map((v) => v.metrics?.[k]).filter((x): x is number => typeof x === "number");
        if (vals.length > 1) best[k] = Math.min(...vals);
      }
      versions.forEach((v, i) => {
        const served = m.served === v.version;
        const promoted = m.promoted === v.version;
        const promote = h("button", { class: "small", "data-promote": `${m.name}:${v.version}`,
          title: "make the inference API serve this version" }, "Promote");
        promote.disabled = served && promoted;
        const err = h("span", { class: "field-error", hidden: true });
        promote.addEventListener("click", () => this.promote(m.name, v.version, promote, err));
        const link = h("a", { href: viewerLink(inference, m.name, globalThis.location?.search ?? "", this.api.prefix),
          target: "_blank", rel: "noopener", title: "the live viewer with this model as its controller" },
        "Open in viewer");
        rows.push(h("tr", { class: i === 0 ? "group" : "", "data-model": m.name, "data-version": String(v.version) },
          h("td", {}, i === 0 ? h("b", { text: m.name }) : null),
          h("td", { text: `v${v.version}` }),
          h("td", { text: v.arch ?? "–" }), h("td", { text: v.preset ?? "–" }), h("td", { class: "muted", title: v.dataset ?? "", text: (v.dataset ?? "–").slice(0, 10) }),
          h("td", { class: "muted nowrap", title: v.created_utc ?? "",
            text: (v.created_utc ?? "").replace("T", " ").replace(/:\d\d(\.\d+)?(Z|[+-]\d\d:\d\d)?$/, "") }),
          ...keys.map((k) => {
            const val = v.metrics?.[k];
            return h("td", { class: `num${typeof val === "number" && best[k] === val ? " best" : ""}`, text: fmtNumber(val) });
          }),
          h("td", {}, served ? h("span", { class: "tag served", text: "served" }) : null,
            promoted ? h("span", { class: "tag promoted", text: "promoted" }) : null),
          h("td", { class: "actions" }, err, promote, served || (m.served == null && i === 0) ? link : null)));
      });
      if (m.error) rows.push(h("tr", {}, h("td", { colspan: String(8 + keys.length), class: "form-error", text: m.error })));
    }
    body.replaceChildren(...rows);
  }

  private promote(name: string, version: number, button: HTMLButtonElement, err: HTMLElement): void {
    button.disabled = true;
    err.hidden = true;
    this.api.post<{ version?: number }>(`/v1/models/${encodeURIComponent(name)}/promote`, { version }).then(() => {
      this.toast(`${name} v${version} promoted: the inference API serves it`, "ok");
      void this.refresh();
    }, (exc: unknown) => {
      button.disabled = false;
      const text = exc instanceof ProblemError ? exc.problem.detail : String(exc);
      if (exc instanceof ProblemError && exc.status === 401) this.unauthorized(text);
      err.textContent = text;
      err.hidden = false;
    });
  }
}

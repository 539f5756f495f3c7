// The console's dashboard (/console): datagen jobs, training runs, the model registry, over the console's API and
// its server push (GET /v1/events, SSE). Plain DOM code like the viewer; charts by uPlot.
import "./style.css";
import { ConsoleApi, consolePrefix, loadKey, saveKey } from "./api";
import { Fig4Chart } from "./charts";
import { h } from "./format";
import { JobsView, type JobEvent } from "./jobs";
import { ModelsView } from "./models";
import { RunsView } from "./runs";

const $ = <T extends HTMLElement = HTMLElement>(id: string): T => document.getElementById(id) as T;

const api = new ConsoleApi(consolePrefix(location.search, location.pathname));
api.key = loadKey();

// --- toasts, banner ----------------------------------------------------------------------------------------
function toast(text: string, kind = "info"): void {
  const el = h("div", { class: `toast ${kind}`, role: kind === "error" ? "alert" : "status", text });
  $("toasts").append(el);
  setTimeout(() => el.remove(), kind === "error" ? 9000 : 4500);
}

const state = { broker: "connecting", streamUp: false, events: 0, resets: 0, healthEvents: [] as string[], error: "" };

function renderHealth(): void {
  const pill = $("broker-pill");
  const banner = $("banner");
  pill.textContent = `broker ${state.broker}`;
  pill.className = `pill ${state.broker === "down" ? "down" : state.broker === "up" || state.broker === "embedded" ? "up" : ""}`;
  if (state.broker === "down") {
    banner.textContent = `The broker (Redis) is unreachable: jobs and runs cannot be started or cancelled until it is back. `
      + `Work already running goes on; this page catches up when it returns.${state.error ? ` (${state.error})` : ""}`;
    banner.className = "banner bad";
    banner.hidden = false;
  } else if (!state.streamUp && state.events > 0) {
    banner.textContent = "Lost the console's event stream: reconnecting…";
    banner.className = "banner";
    banner.hidden = false;
  } else {
    banner.hidden = true;
  }
  document.body.dataset.broker = state.broker;
}

function setHealth(h0: { broker?: string; error?: string | null }): void {
  const before = state.broker;
  state.broker = h0.broker ?? state.broker;
  state.error = h0.error ?? "";
  state.healthEvents.push(state.broker);
  renderHealth();
  if (before === "down" && state.broker !== "down") {
    toast("The broker is back.", "ok");
    void refreshAll();
  }
}

// --- admin key ---------------------------------------------------------------------------------------------
const keyInput = $<HTMLInputElement>("admin-key");
const keyError = $("key-error");
keyInput.value = api.key;
function unauthorized(text: string): void {
  keyError.textContent = `${text}${api.key ? "" : " — enter it here"}`;
  keyError.hidden = false;
  keyInput.setAttribute("aria-invalid", "true");
}
$<HTMLFormElement>("key-form").addEventListener("submit", (ev) => {
  ev.preventDefault();
  api.key = keyInput.value.trim();
  saveKey(api.key);
  keyError.hidden = true;
  keyInput.removeAttribute("aria-invalid");
  toast(api.key ? "Admin key saved for this tab (sessionStorage)." : "Admin key cleared.", "ok");
});

// --- views -------------------------------------------------------------------------------------------------
const jobs = new JobsView(api, $("jobs"), $<HTMLFormElement>("job-form"), toast, unauthorized);
const runs = new RunsView(api, $<HTMLTableElement>("runs").tBodies[0]!, $("loss-chart"), $("loss-empty"),
  $<HTMLFormElement>("run-form"), toast, unauthorized);
const models = new ModelsView(api, $<HTMLTableElement>("models"), $("inference-status"), $("models-error"), toast,
  unauthorized);
jobs.onDatasets = (ids) => runs.setDatasets(ids);
runs.setDatasets([]);
runs.onRegistered = () => void models.refresh();

const smoothing = $<HTMLInputElement>("smoothing");
smoothing.addEventListener("input", () => {
  const w = Number(smoothing.value);
  $("smoothing-out").textContent = w.toFixed(2);
  runs.chart.setSmoothing(w);
});

const fig4 = new Fig4Chart($("fig4-chart"));
$<HTMLInputElement>("fig4-file").addEventListener("change", async (ev) => {
  const file = (ev.target as HTMLInputElement).files?.[0];
  if (!file) return;
  const note = $("fig4-note");
  try {
    note.textContent = `${file.name}: ${fig4.load(JSON.parse(await file.text()))}`;
    note.className = "hint";
  } catch (exc) {
    note.textContent = `${file.name}: ${(exc as Error).message}`;
    note.className = "form-error";
  }
});

// --- tabs --------------------------------------------------------------------------------------------------
const PAGES = ["jobs", "runs", "models"] as const;
function route(): void {
  const want = location.hash.replace("#", "");
  const page = (PAGES as readonly string[]).includes(want) ? want : "jobs";
  for (const p of PAGES) {
    $(`page-${p}`).hidden = p !== page;
    $(`tab-${p}`).setAttribute("aria-selected", String(p === page));
  }
  if (page === "models") void models.refresh();
  window.dispatchEvent(new Event("resize"));
}
window.addEventListener("hashchange", route);
route();

// --- data: first load, the push stream, light polls for what is not pushed ------------------------------------
async function refreshAll(): Promise<void> {
  await Promise.allSettled([jobs.refresh().then(() => jobs.showEmpty()), runs.refresh(), models.refresh(),
    refreshWorkers()]);
}

async function refreshWorkers(): Promise<void> {
  try {
    const w = await api.get<{ broker: string; queues: Record<string, { alive: number }> }>("/v1/workers");
    const q = w.queues ?? {};
    $("workers-pill").textContent = Object.keys(q).length
      ? `workers ${Object.entries(q).map(([name, v]) => `${name} ${v.alive}`).join(" · ")}` : "workers –";
  } catch { $("workers-pill").textContent = "workers –"; }
}

async function loadHealth(): Promise<void> {
  try {
    const hl = await api.get<{ broker: string; env: string; error?: string | null }>("/v1/health");
    $("env-pill").textContent = `env ${hl.env}`;
    setHealth(hl);
  } catch (exc) {
    state.streamUp = false;
    renderHealth();
    toast(`the console: ${(exc as Error).message}`, "error");
  }
}

function connect(): void {
  const es = new EventSource(api.url("/v1/events"));
  es.onopen = () => { state.streamUp = true; renderHealth(); };
  es.onerror = () => { state.streamUp = false; renderHealth(); }; // EventSource reconnects by itself (retry: 1000)
  const parse = (e: MessageEvent): Record<string, unknown> | null => {
    state.events += 1;
    try { return JSON.parse(e.data as string) as Record<string, unknown>; } catch { return null; }
  };
  es.addEventListener("health", (e) => { const d = parse(e as MessageEvent); if (d) setHealth(d); });
  es.addEventListener("job", (e) => { const d = parse(e as MessageEvent); if (d) jobs.apply(d as unknown as JobEvent); });
  es.addEventListener("run", (e) => { const d = parse(e as MessageEvent); if (d) runs.applyStatus(d); });
  es.addEventListener("train", (e) => { const d = parse(e as MessageEvent); if (d) runs.applyTrain(d); });
  // The browser reconnects with Last-Event-ID and the console replays what it missed; when it cannot (the gap is
  // older than its buffer, or the console restarted) it sends one reset: reload every snapshot.
  es.addEventListener("reset", (e) => {
    const d = parse(e as MessageEvent);
    state.resets += 1;
    if (d) void refreshAll();
  });
}

void loadHealth().then(refreshAll).then(connect);
setInterval(() => void refreshWorkers(), 4000);

// --- test hooks (read-only) --------------------------------------------------------------------------------
Object.defineProperty(window, "__console", {
  value: Object.freeze({
    get broker() { return state.broker; },
    get streamUp() { return state.streamUp; },
    get events() { return state.events; },
    get resets() { return state.resets; },
    get healthEvents() { return [...state.healthEvents]; },
    points: (run?: string) => runs.chart.points(run),
    get setDataCalls() { return runs.chart.setDataCalls; },
    get historyFetches() { return { ...runs.historyFetches }; },
    get selected() { return [...runs.selected]; },
    get fig4Curves() { return fig4.curves; },
    job: (id: string) => jobs.jobs.get(id) ?? null,
    run: (id: string) => runs.runs.get(id) ?? null,
    get prefix() { return api.prefix; },
  }),
});

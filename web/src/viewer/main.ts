// The viewer page (/): attach to a session (?session=ID) or create one (POST /v1/sessions, ?controller= and
// ?scenario= optional), draw its Scene, pose it from its Frames, and send the user's commands.
import * as THREE from "three";
import "./style.css";
import type { Frame, Scene, ServerMessage } from "../gen/neckhead/v1/sim_pb";
import { ApiError, SimApi, apiPrefix, apiToken } from "../shared/api";
import { legendTicks, viridisCss } from "../shared/colormap";
import type { Command } from "../shared/decode";
import { SessionStream, type ConnectionState } from "../shared/socket";
import { Character } from "./character";
import { ErrorCharts } from "./charts";
import { controllerLabel, toneLabel } from "./labels";
import { type EdgeMarker, type Rect, edgeMarker, markerLabel } from "./marker";
import { View } from "./view";
import { driveBackNotice, specificForceG, wagonCommand, wagonLabel } from "./wagon";

const $ = <T extends HTMLElement = HTMLElement>(id: string): T => {
  const el = document.getElementById(id);
  if (!el) throw new Error(`missing #${id}`);
  return el as T;
};

interface NoticeEntry {
  kind: "error" | "notice" | "client";
  level: string;
  field: string;
  message: string;
  commandSeq: number;
  at: number;
}

const state = {
  connected: false,
  sessionId: "",
  framesReceived: 0,
  lastFrame: undefined as Frame | undefined,
  scene: undefined as Scene | undefined,
  notices: [] as NoticeEntry[],
  arrivals: [] as number[],
  connection: { kind: "closed" } as ConnectionState,
};

const params = new URLSearchParams(location.search);
const api = new SimApi(apiPrefix(location.search), location.href, apiToken(location.search));
const canvas = $<HTMLCanvasElement>("view");
let view: View | undefined;
let webglError = "";
try {
  view = new View(canvas);
  const fps = Number(params.get("fps"));
  if (fps > 0) view.maxFps = fps;
  view.focusHead = params.get("focus") === "head";
} catch (err) {
  webglError = String(err);
}
const charts = new ErrorCharts($("charts"));
let character: Character | undefined;
let stream: SessionStream | undefined;
let pendingFrame: Frame | undefined;

// --- notices -------------------------------------------------------------------------------------------------

function toast(entry: NoticeEntry): void {
  state.notices.push(entry);
  if (state.notices.length > 200) state.notices.splice(0, state.notices.length - 200);
  const el = document.createElement("div");
  el.className = `toast ${entry.kind === "error" ? "error" : entry.level}`;
  el.setAttribute("role", entry.kind === "error" ? "alert" : "status");
  const title = document.createElement("b");
  title.textContent = entry.kind === "error" ? `Refused: ${entry.field || "message"}` : entry.level || "notice";
  const body = document.createElement("span");
  body.textContent = entry.message;
  el.append(title, body);
  $("toasts").append(el);
  setTimeout(() => el.remove(), entry.kind === "error" ? 9000 : 6000);
}

function clientNotice(message: string, level = "error"): void {
  toast({ kind: "client", level, field: "", message, commandSeq: 0, at: Date.now() });
}

// --- commands ------------------------------------------------------------------------------------------------

function send(command: Command): number {
  if (!stream) return 0;
  const seq = stream.send(command);
  if (seq === 0) clientNotice("not connected: the command was not sent", "warning");
  return seq;
}

let lastDragSend = 0;
let dragTimer: ReturnType<typeof setTimeout> | undefined;
function sendTarget(p: THREE.Vector3, force = false): void {
  const now = performance.now();
  const go = () => {
    lastDragSend = performance.now();
    send({ case: "moveTarget", value: { positionM: [p.x, p.y, p.z] } });
  };
  if (dragTimer) clearTimeout(dragTimer);
  if (force || now - lastDragSend > 33) go();
  else dragTimer = setTimeout(go, 33 - (now - lastDragSend));
}

if (view) {
  view.onDrag = (p) => sendTarget(p);
  view.onDragEnd = (p) => sendTarget(p, true);
  view.onRelease = () => send({ case: "releaseTarget", value: {} });
}

// --- controls ------------------------------------------------------------------------------------------------

const pitch = $<HTMLInputElement>("pitch"), roll = $<HTMLInputElement>("roll");
const lastTouched = new Map<HTMLElement, number>();
function touched(el: HTMLElement): boolean {
  return document.activeElement === el || performance.now() - (lastTouched.get(el) ?? -1e9) < 1500;
}
function shoulders(): void {
  lastTouched.set(pitch, performance.now());
  lastTouched.set(roll, performance.now());
  $("pitch-out").textContent = `${pitch.value}°`;
  $("roll-out").textContent = `${roll.value}°`;
  send({ case: "setShoulders", value: { pitchDeg: Number(pitch.value), rollDeg: Number(roll.value) } });
}
pitch.addEventListener("input", shoulders);
roll.addEventListener("input", shoulders);

const tone = $<HTMLInputElement>("tone");
tone.addEventListener("input", () => {
  lastTouched.set(tone, performance.now());
  $("tone-out").textContent = toneLabel(Number(tone.value));
  send({ case: "setTone", value: { tone: Number(tone.value) } });
});

const wagonSliders = (["x", "y", "z"] as const).map((axis) => $<HTMLInputElement>(`wagon-${axis}`));
function wagonOut(): void {
  for (const [k, el] of wagonSliders.entries()) $(`wagon-${"xyz"[k]}-out`).textContent = `${el.value} cm`;
}
let lastDriveBack = -1e9;
function wagon(): void {
  for (const el of wagonSliders) lastTouched.set(el, performance.now());
  wagonOut();
  const [x, y, z] = wagonSliders.map((el) => Number(el.value));
  const command = wagonCommand(x!, y!, z!);
  // after a long ride the sliders' ±30 cm are far behind: say the wagon drives back, once per drive
  const goal = command.case === "setBase" ? command.value.positionM ?? [] : [];
  const notice = state.lastFrame ? driveBackNotice(state.lastFrame.baseM, goal) : null;
  if (send(command) && notice && performance.now() - lastDriveBack > 6000) {
    lastDriveBack = performance.now();
    clientNotice(notice, "info");
  }
}
for (const el of wagonSliders) el.addEventListener("input", wagon);
$("wagon-release").addEventListener("click", () => {
  for (const el of wagonSliders) lastTouched.delete(el);
  send({ case: "releaseBase", value: {} });
});

const timeScale = $<HTMLInputElement>("time-scale");
timeScale.addEventListener("input", () => {
  lastTouched.set(timeScale, performance.now());
  $("time-scale-out").textContent = `${Number(timeScale.value).toFixed(1)}×`;
  send({ case: "setTimeScale", value: { scale: Number(timeScale.value) } });
});
$<HTMLSelectElement>("stream-rate").addEventListener("change", (e) => {
  send({ case: "setStreamRate", value: { hz: Number((e.target as HTMLSelectElement).value) } });
});
const controllerSel = $<HTMLSelectElement>("controller");
controllerSel.addEventListener("change", () => {
  lastTouched.set(controllerSel, performance.now());
  send({ case: "switchController", value: { controller: controllerSel.value } });
});
const scenarioSel = $<HTMLSelectElement>("scenario");
scenarioSel.addEventListener("change", () => lastTouched.set(scenarioSel, performance.now() + 10_000));
$("play").addEventListener("click", () => {
  if (scenarioSel.value) send({ case: "playScenario", value: { source: { case: "name", value: scenarioSel.value } } });
});
$("pause").addEventListener("click", () => {
  if (state.lastFrame?.paused) send({ case: "resume", value: {} });
  else send({ case: "pause", value: {} });
});
$("reset").addEventListener("click", () => send({ case: "reset", value: {} }));
$("step").addEventListener("click", () => send({ case: "step", value: { ticks: 1 } }));
$("release").addEventListener("click", () => send({ case: "releaseTarget", value: {} }));
$<HTMLInputElement>("scenario-file").addEventListener("change", async (e) => {
  const input = e.target as HTMLInputElement;
  const file = input.files?.[0];
  if (!file) return;
  const text = await file.text();
  send({ case: "playScenario", value: { source: { case: "json", value: text } } });
  input.value = "";
});
$("legend-bar").style.background = viridisCss();
$("legend-ticks").replaceChildren(...legendTicks().map((t) => {
  const span = document.createElement("span");
  span.textContent = t.label;
  span.style.left = `${t.percent.toFixed(1)}%`;
  return span;
}));
$("frame-view").addEventListener("click", () => view?.reframe());
$("target-marker").addEventListener("click", () => view?.reframe());
window.addEventListener("keydown", (e) => {
  const el = e.target as HTMLElement | null;
  if (e.ctrlKey || e.metaKey || e.altKey || (el && /^(INPUT|SELECT|TEXTAREA)$/.test(el.tagName))) return;
  if (e.key === "f" || e.key === "F") view?.reframe();
});

function fillSelect(sel: HTMLSelectElement, names: readonly string[], label: (n: string) => string): void {
  const current = sel.value;
  sel.replaceChildren(...names.map((n) => {
    const o = document.createElement("option");
    o.value = n;
    o.textContent = label(n);
    return o;
  }));
  if (names.includes(current)) sel.value = current;
}

function buildLayerToggles(scene: Scene): void {
  const box = $("layers");
  const layers = scene.layers.length ? scene.layers : [...new Set(scene.muscles.map((m) => m.layer))];
  box.replaceChildren(...layers.map((layer) => {
    const label = document.createElement("label");
    const cb = document.createElement("input");
    cb.type = "checkbox";
    cb.checked = true;
    cb.id = `layer-${layer}`;
    cb.addEventListener("change", () => {
      character?.setLayerVisible(layer, cb.checked);
      view?.invalidate();
    });
    const count = scene.muscles.filter((m) => m.layer === layer).length;
    label.append(cb, document.createTextNode(`${layer} (${count})`));
    return label;
  }));
}

// --- stream --------------------------------------------------------------------------------------------------

function onScene(scene: Scene): void {
  const same = state.scene && character && state.scene.anatomyHash === scene.anatomyHash &&
    state.scene.muscles.length === scene.muscles.length && state.scene.bodies.length === scene.bodies.length;
  state.scene = scene;
  fillSelect(controllerSel, scene.controllers, controllerLabel);
  fillSelect(scenarioSel, scene.scenarios, (n) => n);
  $("hud-session").textContent = scene.sessionId ? `· ${scene.sessionId.slice(0, 8)}` : "";
  if (same) return;
  character = new Character(scene);
  view?.setCharacter(character);
  buildLayerToggles(scene);
}

function onFrame(frame: Frame): void {
  state.framesReceived += 1;
  const now = performance.now();
  state.arrivals.push(now);
  while (state.arrivals.length && state.arrivals[0]! < now - 1000) state.arrivals.shift();
  state.lastFrame = frame;
  pendingFrame = frame;
  charts.push(frame.simTimeS, frame.headErrorDeg, frame.gazeErrorDeg);
}

function onMessage(msg: ServerMessage): void {
  switch (msg.kind.case) {
    case "scene":
      onScene(msg.kind.value);
      break;
    case "frame":
      onFrame(msg.kind.value);
      break;
    case "error": {
      const e = msg.kind.value;
      toast({ kind: "error", level: "error", field: e.field, message: e.message, commandSeq: Number(e.commandSeq), at: Date.now() });
      break;
    }
    case "notice": {
      const n = msg.kind.value;
      toast({ kind: "notice", level: n.level || "info", field: "", message: n.message, commandSeq: 0, at: Date.now() });
      break;
    }
    default:
      break;
  }
}

function onState(s: ConnectionState): void {
  state.connection = s;
  state.connected = s.kind === "open";
  const banner = $("banner");
  if (s.kind === "waiting") {
    banner.hidden = false;
    banner.textContent = `Connection lost (${s.reason}) — reconnecting in ${(s.delayMs / 1000).toFixed(1)} s (attempt ${s.attempt})`;
  } else if (s.kind === "connecting" && s.attempt > 1) {
    banner.hidden = false;
    banner.textContent = `Reconnecting to session ${state.sessionId.slice(0, 8)}… (attempt ${s.attempt})`;
  } else if (s.kind === "open") {
    banner.hidden = true;
  } else if (s.kind === "closed" && s.reason) {
    banner.hidden = false;
    banner.textContent = `Stream closed: ${s.reason}. Reload without ?session= to start a new session.`;
  }
}

// --- drawing and the HUD -------------------------------------------------------------------------------------

function fmt(x: number, digits = 1, unit = ""): string {
  return Number.isFinite(x) ? `${x.toFixed(digits)}${unit}` : "–";
}

function updateHud(f: Frame): void {
  $("hud-sim-time").textContent = fmt(f.simTimeS, 2, " s");
  $("hud-rtf").textContent = fmt(f.realtimeFactor, 2, "×");
  $("hud-fps").textContent = String(state.arrivals.length);
  const c = f.controller;
  $("hud-controller").textContent = c ? controllerLabel(c.active || c.requested) : "–";
  $("hud-controller").title = c ? `requested: ${c.requested}\nactive: ${c.active}\nkind: ${c.kind}` : "";
  $("hud-latency").textContent = fmt(f.controllerLatencyMs, 1, " ms");
  $("hud-head-error").textContent = fmt(f.headErrorDeg, 1, "°");
  $("hud-gaze-error").textContent = fmt(f.gazeErrorDeg, 1, "°");
  $("hud-scenario").textContent = `${f.scenario || "–"}${f.paused ? " (paused)" : ""}`;
  const fb = $("fallback-badge");
  fb.hidden = !c?.fallback;
  $("fallback-reason").textContent = c?.fallback ? c.reason : "";
  $("collapse-badge").hidden = !f.collapsed;
  $("collapse-reason").textContent = f.collapsed ? f.collapseReason : "";
  $("pause").textContent = f.paused ? "Resume" : "Pause";
  $<HTMLButtonElement>("step").disabled = !f.paused;
  if (!touched(pitch)) {
    pitch.value = String(Math.round(f.shoulderPitchDeg));
    $("pitch-out").textContent = `${pitch.value}°`;
  }
  if (!touched(roll)) {
    roll.value = String(Math.round(f.shoulderRollDeg));
    $("roll-out").textContent = `${roll.value}°`;
  }
  $("hud-wagon").textContent = wagonLabel(f.baseM);
  $("hud-gload").textContent = fmt(specificForceG(f.specificForceMS2), 2, " g");
  $("wagon-live").hidden = !f.baseLive;
  if (f.baseM.length >= 3 && !wagonSliders.some(touched)) {
    wagonSliders.forEach((el, k) => {
      el.value = String(Math.max(-30, Math.min(30, Math.round(100 * f.baseM[k]!))));
    });
    wagonOut();
  }
  if (!touched(tone)) {
    tone.value = String(f.tone);
    $("tone-out").textContent = toneLabel(f.tone);
  }
  const requested = c?.requested ?? "";
  if (!touched(controllerSel) && requested && state.scene?.controllers.includes(requested)) controllerSel.value = requested;
  if (!touched(scenarioSel) && f.scenario && state.scene?.scenarios.includes(f.scenario)) scenarioSel.value = f.scenario;
  if (!touched(timeScale) && f.timeScale > 0) {
    timeScale.value = String(f.timeScale);
    $("time-scale-out").textContent = `${f.timeScale.toFixed(1)}×`;
  }
}

// --- the gaze target's edge marker -----------------------------------------------------------------------------

const marker = { el: $<HTMLButtonElement>("target-marker"), arrow: $("target-marker-arrow"), label: $("target-marker-label") };
let markerState: (EdgeMarker & { label: string }) | null = null;

function rectIn(el: HTMLElement, origin: DOMRect): Rect {
  const r = el.getBoundingClientRect();
  return { left: r.left - origin.left, top: r.top - origin.top, right: r.right - origin.left, bottom: r.bottom - origin.top };
}

/** Show the marker at the view's edge, pointing at the doll, while the doll does not show (off the canvas, behind
 * the camera or under a panel); hide it when the doll shows. */
function updateMarker(): void {
  if (!view || !character) return;
  const origin = canvas.getBoundingClientRect();
  const w = origin.width, h = origin.height;
  const panels = [$("hud"), $("controls"), $("charts")].map((el) => rectIn(el, origin));
  const [hud, controls, chartsRect] = panels as [Rect, Rect, Rect];
  // the view's clear middle: right of the HUD, left of the controls, above the charts (the whole canvas when a
  // small window leaves no such middle)
  let clear: Rect = { left: hud.right + 8, top: 12, right: controls.left - 8, bottom: chartsRect.top - 8 };
  if (clear.right - clear.left < 160 || clear.bottom - clear.top < 120) clear = { left: 0, top: 0, right: w, bottom: h };
  const doll = character.doll.getWorldPosition(new THREE.Vector3());
  const m = edgeMarker(view.screenPoint(doll), { left: 0, top: 0, right: w, bottom: h }, panels, clear,
    { x: marker.el.offsetWidth / 2 || 56, y: marker.el.offsetHeight / 2 || 16 });
  if (!m) {
    if (markerState) marker.el.hidden = true;
    markerState = null;
    return;
  }
  const label = markerLabel(doll.distanceTo(character.headCentre()));
  const moved = !markerState || Math.abs(markerState.x - m.x) > 0.5 || Math.abs(markerState.y - m.y) > 0.5 ||
    Math.abs(markerState.angleRad - m.angleRad) > 0.01 || markerState.label !== label;
  if (!moved) return;
  marker.el.hidden = false;
  marker.el.style.left = `${m.x.toFixed(1)}px`; // #app and the canvas share their origin
  marker.el.style.top = `${m.y.toFixed(1)}px`;
  marker.arrow.style.transform = `rotate(${m.angleRad.toFixed(3)}rad)`;
  marker.label.textContent = label;
  marker.el.title = `The gaze target (the doll) is out of view, ${label.replace("doll ", "")} from the head. Click to frame the head and the doll (F).`;
  markerState = { ...m, label };
}

let lastHud = 0;
function tick(): void {
  const f = pendingFrame;
  if (f && character && view) {
    pendingFrame = undefined;
    character.apply(f, view.dragging);
    view.frameOnce(f.simTimeS);
    view.follow(character.baseTranslation(), f.simTimeS);
    view.invalidate();
  }
  const now = performance.now();
  if (view && character) {
    view.keepHeadAndDollInView(now);
    updateMarker();
  }
  if (state.lastFrame && now - lastHud > 100) {
    lastHud = now;
    updateHud(state.lastFrame);
  }
  requestAnimationFrame(tick);
}
requestAnimationFrame(tick);
// the HUD's frames/s also when the tab is hidden or drawing lags
setInterval(() => {
  const now = performance.now();
  while (state.arrivals.length && state.arrivals[0]! < now - 1000) state.arrivals.shift();
  $("hud-fps").textContent = String(state.arrivals.length);
}, 500);

// --- test hooks (read-only) ----------------------------------------------------------------------------------

const MUSCLE_SAMPLE = [0, 7, 15, 23, 31, 39, 47, 55, 63, 71];

const hooks = {
  get connected() { return state.connected; },
  get sessionId() { return state.sessionId; },
  get framesReceived() { return state.framesReceived; },
  get framesPerSecond() { return state.arrivals.length; },
  get lastFrame() {
    const f = state.lastFrame;
    if (!f) return null;
    return {
      seq: Number(f.seq), simTime: f.simTimeS, headYawDeg: f.headYawDeg, headPitchDeg: f.headPitchDeg,
      headErrorDeg: f.headErrorDeg, gazeErrorDeg: f.gazeErrorDeg, shoulderPitchDeg: f.shoulderPitchDeg,
      shoulderRollDeg: f.shoulderRollDeg, targetM: [...f.targetM], eyeAnglesDeg: [...f.eyeAnglesDeg],
      faceWeights: [...f.faceWeights], paused: f.paused, timeScale: f.timeScale, scenario: f.scenario,
      lastCommandSeq: Number(f.lastCommandSeq), realtimeFactor: f.realtimeFactor,
      baseM: [...f.baseM], baseLive: f.baseLive, specificForceMS2: [...f.specificForceMS2],
      controller: { requested: f.controller?.requested ?? "", active: f.controller?.active ?? "",
        fallback: f.controller?.fallback ?? false, reason: f.controller?.reason ?? "", kind: f.controller?.kind ?? "" },
    };
  },
  get baseQuat() { return character ? character.baseQuat() : null; },
  /** The drawn base's world position (metres). */
  get basePosition() { return character ? character.baseTranslation() : null; },
  get framings() { return view?.framings ?? 0; },
  /** The gaze target's edge marker: shown (the doll out of view), where (canvas CSS pixels), its arrow's angle
   * (degrees, 0 right, 90 down) and its text. */
  get targetMarker() {
    const m = markerState;
    return m ? { shown: !marker.el.hidden, x: m.x, y: m.y, angleDeg: (m.angleRad * 180) / Math.PI, label: m.label }
      : { shown: !marker.el.hidden, x: 0, y: 0, angleDeg: 0, label: "" };
  },
  /** The wagon follower and the keep-in-view framing: the anchor (m), whether it follows, the camera's distance. */
  get follow() {
    if (!view) return null;
    return { anchor: view.follower.anchor ? [...view.follower.anchor] : null, engaged: view.follower.engaged,
      offsetM: view.follower.offsetM, keepInView: view.keepInView,
      distanceM: view.camera.position.distanceTo(view.controls.target) };
  },
  get notices() { return state.notices.map((n) => ({ ...n })); },
  get webgl() { return view ? { ...view.webgl } : { version: 0, renderer: "", vendor: "", error: webglError }; },
  get connection() { return { ...state.connection }; },
  get scene() {
    const s = state.scene;
    if (!s || !character) return null;
    return {
      muscles: character.muscles.length,
      muscleObjects: character.root.children.filter((c) => c.name.startsWith("muscle:")).length,
      visibleMuscles: character.muscles.filter((m) => m.line.visible).length,
      skull: !!character.skull,
      bodies: s.bodies.map((b) => b.name),
      controllers: [...s.controllers],
      scenarios: [...s.scenarios],
      layers: [...s.layers],
      expressions: [...(s.face?.expressions ?? [])],
      eyes: [...(s.eyes?.bodies ?? [])],
      meshes: s.meshes.length,
      meshGeomsDrawn: character.bodies.reduce(
        (n, b) => n + b.children.filter((c) => c instanceof THREE.Mesh && c.userData.sceneMesh === true).length, 0),
    };
  },
  get renders() { return view?.rendersDone ?? 0; },
  muscleColorSample(): string[] {
    return character ? MUSCLE_SAMPLE.filter((k) => k < character!.muscles.length).map((k) => character!.muscles[k]!.color) : [];
  },
  dollScreenPosition(): { x: number; y: number } | null {
    return character && view ? view.screenOf(character.doll.getWorldPosition(new THREE.Vector3())) : null;
  },
  dollWorldPosition(): number[] | null {
    return character ? character.doll.getWorldPosition(new THREE.Vector3()).toArray() : null;
  },
  /** Canvas pixel coordinates of a world point (metres). */
  screenOf(p: number[]): { x: number; y: number } | null {
    return view ? view.screenOf(new THREE.Vector3(p[0], p[1], p[2])) : null;
  },
  camera() {
    if (!view) return null;
    return { position: view.camera.position.toArray(), direction: view.camera.getWorldDirection(new THREE.Vector3()).toArray(),
      target: view.controls.target.toArray() };
  },
  /** The eyes' midpoint in the world (metres), from the drawn eye bodies. */
  eyesWorldPosition(): number[] | null {
    const eyes = (state.scene?.eyes?.bodies ?? []).map((b) => character?.bodies[b]).filter((g) => !!g);
    if (!eyes.length) return null;
    const m = new THREE.Vector3();
    for (const e of eyes) m.add(e!.getWorldPosition(new THREE.Vector3()));
    return m.multiplyScalar(1 / eyes.length).toArray();
  },
  /** The canvas as drawn (a PNG data URL), read back right after a render. */
  canvasSnapshot(): string {
    return view ? view.snapshot() : "";
  },
  headWorldPosition(): number[] | null {
    return character ? character.headCentre().toArray() : null;
  },
};
Object.defineProperty(window, "__neckhead", { value: Object.freeze(hooks), writable: false, configurable: false });

// --- start ---------------------------------------------------------------------------------------------------

async function start(): Promise<void> {
  if (webglError) {
    const b = $("banner");
    b.hidden = false;
    b.textContent = `No WebGL2 here: ${webglError}`;
  }
  let id = params.get("session") ?? "";
  if (!id) {
    try {
      const info = await api.createSession({
        controller: params.get("controller") ?? undefined,
        scenario: params.get("scenario") ?? undefined,
        model: params.get("model") ?? undefined,
      });
      id = info.id;
      const u = new URL(location.href);
      u.searchParams.set("session", id);
      history.replaceState(null, "", u); // a reload re-attaches to the same session
    } catch (err) {
      const b = $("banner");
      b.hidden = false;
      b.textContent = err instanceof ApiError ? `Could not create a session: ${err.message}` : `Could not reach the service: ${String(err)}`;
      return;
    }
  }
  state.sessionId = id;
  stream = new SessionStream(api.streamUrl(id), { backoff: { initialMs: 300, maxMs: 5000 } });
  stream.onMessage = onMessage;
  stream.onState = onState;
  stream.onDecodeError = (err) => clientNotice(`a message from the server could not be read: ${String(err)}`);
  stream.start();
}
void start();

// The 3D view: renderer, lights, camera with OrbitControls, and the doll drag (in the camera-facing plane through
// the doll). Renders only when something changed (software WebGL here is slow).
import * as THREE from "three";
import { OrbitControls } from "three/examples/jsm/controls/OrbitControls.js";
import type { Character } from "./character";
import { FIT_MAX_TARGET_M, KeepInView, frameCamera } from "./framing";
import type { ScreenPoint } from "./marker";
import { WagonFollower } from "./wagon";

/** The floor grid's spacing: the grid moves with the followed wagon in whole cells, so it reads as fixed. */
export const GRID_CELL_M = 0.1;

export interface WebGLInfo {
  version: number;
  renderer: string;
  vendor: string;
  error?: string;
}

/** Whether WebGL2 here is rasterized in software (probed on a throwaway canvas). */
export function isSoftwareRenderer(): boolean {
  const gl = document.createElement("canvas").getContext("webgl2");
  if (!gl) return false;
  const dbg = gl.getExtension("WEBGL_debug_renderer_info");
  const name = String(dbg ? gl.getParameter(dbg.UNMASKED_RENDERER_WEBGL) : gl.getParameter(gl.RENDERER));
  gl.getExtension("WEBGL_lose_context")?.loseContext();
  return /swiftshader|llvmpipe|softpipe|software/i.test(name);
}

export class View {
  readonly renderer: THREE.WebGLRenderer;
  readonly scene = new THREE.Scene();
  readonly camera = new THREE.PerspectiveCamera(35, 1, 0.01, 20);
  readonly controls: OrbitControls;
  readonly webgl: WebGLInfo;
  character: Character | undefined;
  dragging = false;
  /** Called with the doll's new world position while it is dragged (throttling is the caller's). */
  onDrag: (p: THREE.Vector3) => void = () => {};
  onDragEnd: (p: THREE.Vector3) => void = () => {};
  onRelease: () => void = () => {};
  private dirty = true;
  private readonly raycaster = new THREE.Raycaster();
  private readonly plane = new THREE.Plane();
  private framed = false;
  /** How many times the camera was framed (the first frame, a new scene, the F key or the button). */
  framings = 0;
  readonly follower = new WagonFollower();
  private readonly floor: THREE.Mesh;
  private readonly grid: THREE.GridHelper;
  rendersDone = 0;
  maxFps = 30;
  /** Frame the head and neck only (?focus=head), not the doll. */
  focusHead = false;
  /** Keep the head and the doll in view (backing the camera off) until the user orbits, pans or zooms. */
  keepInView = true;
  private readonly fit = new KeepInView();
  private lastFitMs = Number.NaN;

  constructor(readonly canvas: HTMLCanvasElement) {
    // a software rasterizer (SwiftShader, llvmpipe) shares the CPU with everything else: no MSAA, fewer draws
    const software = isSoftwareRenderer();
    this.renderer = new THREE.WebGLRenderer({ canvas, antialias: !software, alpha: true, powerPreference: "high-performance" });
    if (software) this.maxFps = 12;
    const gl = this.renderer.getContext();
    const dbg = gl.getExtension("WEBGL_debug_renderer_info");
    this.webgl = {
      version: typeof WebGL2RenderingContext !== "undefined" && gl instanceof WebGL2RenderingContext ? 2 : 1,
      renderer: String(dbg ? gl.getParameter(dbg.UNMASKED_RENDERER_WEBGL) : gl.getParameter(gl.RENDERER)),
      vendor: String(dbg ? gl.getParameter(dbg.UNMASKED_VENDOR_WEBGL) : gl.getParameter(gl.VENDOR)),
    };
    this.renderer.setPixelRatio(software ? 0.7 : Math.min(window.devicePixelRatio || 1, 2)); // fewer pixels to rasterize on the CPU
    this.renderer.outputColorSpace = THREE.SRGBColorSpace;
    this.renderer.toneMapping = THREE.ACESFilmicToneMapping;
    this.renderer.toneMappingExposure = 1.05;

    this.camera.up.set(0, 0, 1);
    this.camera.position.set(0.75, 0.5, 0.3);
    this.controls = new OrbitControls(this.camera, canvas);
    this.controls.enableDamping = false;
    this.controls.target.set(0.05, 0, 0.12);
    this.controls.addEventListener("change", () => this.invalidate());
    // the user took the camera: from now on their view, not the keep-in-view framing (F gives it back)
    this.controls.addEventListener("start", () => {
      this.keepInView = false;
    });

    this.scene.add(new THREE.HemisphereLight(0xe8eeff, 0x40362c, 1.25));
    const key = new THREE.DirectionalLight(0xfff4e6, 2.4);
    key.position.set(1.2, 0.9, 1.4);
    const fill = new THREE.DirectionalLight(0xcfe0ff, 0.7);
    fill.position.set(0.6, -1.2, 0.3);
    const rim = new THREE.DirectionalLight(0xffffff, 1.1);
    rim.position.set(-1.2, 0.2, 0.8);
    this.scene.add(key, fill, rim);

    // a soft floor disc under the shoulders, with a square grid (the wagon's travel shows against it)
    const floor = new THREE.Mesh(new THREE.CircleGeometry(0.6, 48),
      new THREE.MeshStandardMaterial({ color: 0x9aa4b2, roughness: 0.95, transparent: true, opacity: 0.45 }));
    floor.position.z = -0.13;
    floor.name = "floor";
    this.scene.add(floor);
    this.floor = floor;
    const grid = new THREE.GridHelper(1.2, Math.round(1.2 / GRID_CELL_M), 0x7c8696, 0x8f99a8);
    grid.rotation.x = Math.PI / 2;
    grid.position.z = -0.129;
    grid.name = "grid";
    this.scene.add(grid);
    this.grid = grid;

    // capture: the doll grab runs before OrbitControls sees the press
    canvas.addEventListener("pointerdown", (e) => this.pointerDown(e), { capture: true });
    canvas.addEventListener("pointermove", (e) => this.pointerMove(e));
    canvas.addEventListener("pointerup", (e) => this.pointerUp(e));
    canvas.addEventListener("pointercancel", (e) => this.pointerUp(e));
    canvas.addEventListener("dblclick", (e) => {
      if (this.hitDoll(e)) this.onRelease();
    });
    new ResizeObserver(() => this.resize()).observe(canvas);
    this.resize();
    // draw at most `maxFps` times a second (software WebGL is slow; the simulation shares the CPU)
    let lastRender = 0;
    const loop = (now: number) => {
      if (this.dirty && now - lastRender >= 1000 / this.maxFps - 1) {
        lastRender = now;
        this.dirty = false;
        this.renderer.render(this.scene, this.camera);
        this.rendersDone += 1;
      }
      requestAnimationFrame(loop);
    };
    requestAnimationFrame(loop);
  }

  /** Draw now and read the canvas back as a PNG data URL (in the same task, so the drawing buffer is intact). */
  snapshot(): string {
    this.renderer.render(this.scene, this.camera);
    return this.canvas.toDataURL("image/png");
  }

  invalidate(): void {
    this.dirty = true;
  }

  setCharacter(c: Character): void {
    if (this.character) this.scene.remove(this.character.root);
    this.character = c;
    this.scene.add(c.root);
    this.framed = false; // a new scene: frame it at its first frame
    this.invalidate();
  }

  /** Frame the camera again at the next frame (the F key, the Frame button). */
  reframe(): void {
    this.framed = false;
    this.invalidate();
  }

  /** Keep the wagon in view: move the camera (and the floor, in whole grid cells) by the follower's step. */
  follow(base: readonly number[], simTimeS: number): void {
    const [dx, dy, dz] = this.follower.update(base, simTimeS);
    if (dx !== 0 || dy !== 0 || dz !== 0) {
      const d = new THREE.Vector3(dx, dy, dz);
      this.camera.position.add(d);
      this.controls.target.add(d);
      this.controls.update();
    }
    this.placeFloor();
  }

  private placeFloor(): void {
    const a = this.follower.anchor;
    if (!a) return;
    const snap = (v: number) => Math.round(v / GRID_CELL_M) * GRID_CELL_M;
    this.floor.position.set(a[0], a[1], -0.13);
    this.grid.position.set(snap(a[0]), snap(a[1]), -0.129);
    this.invalidate();
  }

  /** Point the camera at the head and the doll, once per framing (the user's orbit is kept after). */
  frameOnce(simTimeS = Number.NaN): void {
    if (this.framed || !this.character) return;
    this.framed = true;
    this.framings += 1;
    this.follower.reset(this.character.baseTranslation(), simTimeS);
    this.placeFloor();
    const head = this.character.headCentre();
    // ?focus=head: the head and the neck below it instead of head and doll
    const doll = this.focusHead ? head.clone().add(new THREE.Vector3(0.02, 0, -0.16)) : this.character.doll.position.clone();
    const centre = frameCamera(this.camera, head, doll);
    this.controls.target.copy(centre);
    this.controls.update();
    this.keepInView = true;
    this.fit.reset(this.camera.position.distanceTo(centre));
    this.invalidate();
  }

  /**
   * The keep-in-view framing: while the doll is within FIT_MAX_TARGET_M of the head, back the camera off along its
   * line of sight (critically damped) just far enough that both stay inside FIT_BOX, and never come closer by
   * itself (a view that breathes in and out with the doll's circles would be worse). Judged where head and doll
   * will be once the wagon follower has caught up, so a ride's start does not back it off for good. Stops for
   * good once the user orbits, pans or zooms (until F); off with ?focus=head and while the doll is dragged.
   */
  keepHeadAndDollInView(nowMs: number): void {
    const dt = Number.isFinite(this.lastFitMs) ? Math.min(0.1, Math.max(0, (nowMs - this.lastFitMs) / 1000)) : 0;
    this.lastFitMs = nowMs;
    if (!this.keepInView || !this.framed || !this.character || this.dragging || this.focusHead) return;
    const target = this.controls.target;
    const head = this.character.headCentre();
    const doll = this.character.doll.getWorldPosition(new THREE.Vector3());
    const points: THREE.Vector3[] = [];
    if (head.distanceTo(doll) <= FIT_MAX_TARGET_M) {
      // on the road only, as the follower moves (its anchor is where the base will be once it has caught up)
      const a = this.follower.anchor, b = this.character.baseTranslation();
      const shift = a ? new THREE.Vector3(a[0] - b[0], a[1] - b[1], 0) : new THREE.Vector3();
      points.push(head.add(shift), doll.add(shift));
    }
    const d = this.fit.step(this.camera, target, points, dt);
    if (d === null) return;
    const dir = this.camera.position.clone().sub(target).normalize();
    this.camera.position.copy(target).addScaledVector(dir, d);
    this.controls.update();
  }

  /** Where a world point is on the canvas (CSS pixels), and whether it is behind the camera (then its mirror in
   * front of it, which lies on the point's side of the view). */
  screenPoint(p: THREE.Vector3): ScreenPoint {
    this.camera.updateMatrixWorld(true);
    const q = p.clone().applyMatrix4(this.camera.matrixWorldInverse);
    const behind = q.z > -this.camera.near;
    if (behind) q.z = -Math.max(Math.abs(q.z), this.camera.near);
    const v = q.applyMatrix4(this.camera.projectionMatrix);
    return { x: ((v.x + 1) / 2) * this.canvas.clientWidth, y: ((1 - v.y) / 2) * this.canvas.clientHeight, behind };
  }

  private resize(): void {
    const w = this.canvas.clientWidth || 1, h = this.canvas.clientHeight || 1;
    this.renderer.setSize(w, h, false);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    this.invalidate();
  }

  private ndc(e: { clientX: number; clientY: number }): THREE.Vector2 {
    const r = this.canvas.getBoundingClientRect();
    return new THREE.Vector2(((e.clientX - r.left) / r.width) * 2 - 1, -((e.clientY - r.top) / r.height) * 2 + 1);
  }

  private hitDoll(e: { clientX: number; clientY: number }): boolean {
    if (!this.character) return false;
    this.raycaster.setFromCamera(this.ndc(e), this.camera);
    return this.raycaster.intersectObject(this.character.dollPick, false).length > 0;
  }

  private pointerDown(e: PointerEvent): void {
    if (e.button !== 0 || !this.character || !this.hitDoll(e)) return;
    this.dragging = true;
    this.controls.enabled = false;
    const normal = this.camera.getWorldDirection(new THREE.Vector3());
    this.plane.setFromNormalAndCoplanarPoint(normal, this.character.doll.position);
    this.canvas.setPointerCapture(e.pointerId);
    this.canvas.style.cursor = "grabbing";
    e.preventDefault();
    e.stopImmediatePropagation();
  }

  private dragPoint(e: PointerEvent): THREE.Vector3 | undefined {
    this.raycaster.setFromCamera(this.ndc(e), this.camera);
    const p = new THREE.Vector3();
    return this.raycaster.ray.intersectPlane(this.plane, p) ?? undefined;
  }

  private pointerMove(e: PointerEvent): void {
    if (!this.dragging || !this.character) {
      this.canvas.style.cursor = this.character && this.hitDoll(e) ? "grab" : "";
      return;
    }
    const p = this.dragPoint(e);
    if (!p) return;
    this.character.doll.position.copy(p);
    this.invalidate();
    this.onDrag(p);
  }

  private pointerUp(e: PointerEvent): void {
    if (!this.dragging || !this.character) return;
    this.dragging = false;
    this.controls.enabled = true;
    this.canvas.style.cursor = "";
    if (this.canvas.hasPointerCapture(e.pointerId)) this.canvas.releasePointerCapture(e.pointerId);
    this.onDragEnd(this.character.doll.position.clone());
  }

  /** Canvas pixel coordinates (CSS pixels, origin top-left) of a world point. */
  screenOf(p: THREE.Vector3): { x: number; y: number } {
    const v = p.clone().project(this.camera);
    return { x: ((v.x + 1) / 2) * this.canvas.clientWidth, y: ((1 - v.y) / 2) * this.canvas.clientHeight };
  }
}

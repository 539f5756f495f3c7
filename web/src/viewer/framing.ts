// The camera's framing as pure geometry (three.js math, no DOM): where the first frame, F and the Frame button put
// the camera, and how far it must back off along its line of sight to keep the head and the doll in view.
import * as THREE from "three";

/** A box in normalized device coordinates (x, y in −1…1): where on the canvas points must fall. */
export interface NdcBox {
  xAbs: number;
  yMin: number;
  yMax: number;
}

/** The framing's box: the middle of the view, clear of the side panels (HUD, controls) and above the charts. */
export const FRAME_BOX: NdcBox = { xAbs: 0.58, yMin: -0.3, yMax: 0.5 };
/** The keep-in-view box: as wide, a little taller (still clear of the panels at the viewer's 1280×800). */
export const FIT_BOX: NdcBox = { xAbs: 0.58, yMin: -0.45, yMax: 0.75 };
/** The farthest the keep-in-view framing backs the camera off its target (the head is small beyond it). */
export const FIT_MAX_DISTANCE_M = 3.5;
/** The keep-in-view framing backs off at most this many times the framed distance (the head drawn no smaller than
 * 1/this of its framed size: the face and the muscles are what the viewer is for); beyond, the edge marker. */
export const FIT_MAX_FACTOR = 1.5;
/** The keep-in-view framing holds the doll while it is this close to the head (the library's dolls ride 0.8–1 m
 * from the eyes); a doll farther away (held far off, left behind by the wagon) is pointed at by the edge marker. */
export const FIT_MAX_TARGET_M = 1.6;
/** How fast the keep-in-view framing backs the camera off (critically damped, rad/s: there in about 1 s). */
export const FIT_OMEGA_RAD_S = 4;
/** The direction the camera frames from: the front, a little to the left and above. */
export const FRAME_DIRECTION = new THREE.Vector3(0.92, 0.42, 0.16).normalize();

/** Whether every point projects inside the box, in front of the camera (the camera's matrices current). */
export function fitsIn(camera: THREE.Camera, points: readonly THREE.Vector3[], box: NdcBox): boolean {
  return points.every((p) => {
    const v = p.clone().project(camera);
    return Math.abs(v.x) < box.xAbs && v.y > box.yMin && v.y < box.yMax && v.z < 1;
  });
}

/**
 * Put the camera where the framing looks at the head and the doll: from FRAME_DIRECTION, the nearest distance that
 * keeps both inside FRAME_BOX (dragging the doll to the left, the camera's side, stays on screen). Returns the
 * point it looks at (the orbit's target).
 */
export function frameCamera(camera: THREE.PerspectiveCamera, head: THREE.Vector3, doll: THREE.Vector3): THREE.Vector3 {
  const centre = head.clone().lerp(doll, 0.4);
  centre.z -= 0.03;
  for (let d = 0.45; d < 4; d += 0.05) {
    camera.position.copy(centre).addScaledVector(FRAME_DIRECTION, d);
    camera.lookAt(centre);
    camera.updateMatrixWorld(true);
    if (fitsIn(camera, [head, doll], FRAME_BOX)) break;
  }
  return centre;
}

/**
 * The smallest distance from `target` along the camera's current line of sight at which every point projects
 * inside `box` (the camera's orientation kept, only its distance changes), or `current` when they already fit
 * there; at most `maxM`. Exact: in the camera's basis a point's lateral offsets stay as they are and only its depth
 * grows with the distance, so each bound is linear in it.
 */
export function fitDistance(
  camera: THREE.PerspectiveCamera,
  target: THREE.Vector3,
  points: readonly THREE.Vector3[],
  box: NdcBox,
  current: number,
  maxM = FIT_MAX_DISTANCE_M,
): number {
  camera.updateMatrixWorld(true);
  const e = camera.matrixWorld.elements;
  const right = new THREE.Vector3(e[0], e[1], e[2]).normalize();
  const up = new THREE.Vector3(e[4], e[5], e[6]).normalize();
  const back = new THREE.Vector3(e[8], e[9], e[10]).normalize();
  const tanY = Math.tan(THREE.MathUtils.degToRad(camera.fov) / 2) / camera.zoom;
  const tanX = tanY * camera.aspect;
  let need = current;
  for (const p of points) {
    const rel = p.clone().sub(target);
    const a = rel.dot(right), b = rel.dot(up), c = rel.dot(back);
    // the point's depth in front of the camera at distance d is d − c; each bound asks depth > |offset| / (box · tan)
    need = Math.max(need, c + camera.near * 2, c + Math.abs(a) / (box.xAbs * tanX));
    if (b > 0) need = Math.max(need, c + b / (box.yMax * tanY));
    if (b < 0) need = Math.max(need, c + -b / (-box.yMin * tanY));
  }
  return Math.min(need, Math.max(maxM, current));
}

/**
 * One step of a critically damped approach of `x` (with rate `v`) to `goal` over dt seconds at ω: exact, so it
 * neither overshoots nor goes unstable at a slow frame. Returns the new [x, v].
 */
export function criticallyDamped(x: number, v: number, goal: number, omega: number, dt: number): [number, number] {
  const e0 = x - goal, c = v + omega * e0, decay = Math.exp(-omega * dt);
  return [goal + (e0 + c * dt) * decay, (v - omega * c * dt) * decay];
}

/**
 * The keep-in-view framing's state: the camera distance it is backing off to (only ever farther: a view that
 * breathes in and out with the doll's circles would be worse than one a little farther off) and the rate it moves.
 */
export class KeepInView {
  framedM = 0;
  goalM = 0;
  rateMS = 0;

  constructor(readonly maxFactor = FIT_MAX_FACTOR) {}

  /** Start from the framed distance. */
  reset(distanceM: number): void {
    this.framedM = distanceM;
    this.goalM = distanceM;
    this.rateMS = 0;
  }

  /**
   * One step of dt seconds for a camera looking at `target`: the goal grows to what keeps `points` inside FIT_BOX
   * (none given: it stays), and the camera's new distance from the target comes back (null: it stays put).
   */
  step(camera: THREE.PerspectiveCamera, target: THREE.Vector3, points: readonly THREE.Vector3[], dtS: number): number | null {
    const current = camera.position.distanceTo(target);
    const most = Math.max(current, Math.min(FIT_MAX_DISTANCE_M, this.maxFactor * this.framedM));
    if (points.length) this.goalM = Math.max(this.goalM, fitDistance(camera, target, points, FIT_BOX, current, most));
    if (Math.abs(this.goalM - current) < 1e-4 && Math.abs(this.rateMS) < 1e-4) return null;
    const [d, v] = criticallyDamped(current, this.rateMS, this.goalM, FIT_OMEGA_RAD_S, dtS);
    this.rateMS = v;
    return d;
  }
}

import * as THREE from "three";
import { describe, expect, it } from "vitest";
import {
  FIT_BOX,
  FIT_MAX_FACTOR,
  FIT_MAX_TARGET_M,
  FRAME_BOX,
  KeepInView,
  criticallyDamped,
  fitDistance,
  fitsIn,
  frameCamera,
} from "../src/viewer/framing";
import { isShown, type Rect } from "../src/viewer/marker";
import { WagonFollower } from "../src/viewer/wagon";
import { at, frameTimes, libraryScenario } from "./scenario";

/** The skull's centre over the base at rest (neck72): the tests' head, carried by the wagon. */
const HEAD_OVER_BASE = new THREE.Vector3(0.0416, 0, 0.181);
const CANVAS: Rect = { left: 0, top: 0, right: 1280, bottom: 800 };
const PANELS: Rect[] = [
  { left: 12, top: 12, right: 246, bottom: 240 }, // HUD
  { left: 1016, top: 12, right: 1270, bottom: 790 }, // controls
  { left: 12, top: 606, right: 534, bottom: 790 }, // charts
];

function camera(): THREE.PerspectiveCamera {
  const c = new THREE.PerspectiveCamera(35, 1280 / 800, 0.01, 20);
  c.up.set(0, 0, 1);
  return c;
}

function place(c: THREE.PerspectiveCamera, target: THREE.Vector3, d: number): void {
  const dir = c.position.clone().sub(target).normalize();
  c.position.copy(target).addScaledVector(dir, d);
  c.lookAt(target);
  c.updateMatrixWorld(true);
}

function shown(c: THREE.PerspectiveCamera, p: THREE.Vector3): boolean {
  const v = p.clone().project(c);
  return isShown({ x: ((v.x + 1) / 2) * 1280, y: ((1 - v.y) / 2) * 800, behind: v.z > 1 }, CANVAS, PANELS);
}

describe("the framing", () => {
  it("frames the head and the doll inside the middle of the view", () => {
    const c = camera();
    const head = HEAD_OVER_BASE.clone(), doll = new THREE.Vector3(1.09, 0, 0.17);
    frameCamera(c, head, doll);
    expect(fitsIn(c, [head, doll], FRAME_BOX)).toBe(true);
  });

  it("backs off just far enough: at fitDistance the points fit, 3% nearer one does not", () => {
    const c = camera();
    const head = HEAD_OVER_BASE.clone();
    const target = frameCamera(c, head, new THREE.Vector3(1.09, 0, 0.17));
    const framed = c.position.distanceTo(target);
    // the doll swung to the camera's side, raised 38°, low and to the right
    for (const doll of [new THREE.Vector3(0.7, 0.5, 0.1), new THREE.Vector3(0.8, 0, 0.8), new THREE.Vector3(1.0, -0.4, -0.1)]) {
      expect(fitsIn(c, [head, doll], FIT_BOX)).toBe(false);
      const d = fitDistance(c, target, [head, doll], FIT_BOX, framed, 10);
      expect(d).toBeGreaterThan(framed);
      place(c, target, d * 1.001);
      expect(fitsIn(c, [head, doll], FIT_BOX)).toBe(true);
      place(c, target, d * 0.97);
      expect(fitsIn(c, [head, doll], FIT_BOX)).toBe(false);
      place(c, target, framed);
    }
    expect(fitDistance(c, target, [head], FIT_BOX, framed)).toBe(framed); // fits already: stays
    expect(fitDistance(c, target, [new THREE.Vector3(0, 3, 0)], FIT_BOX, framed, 2)).toBe(2); // at most maxM
  });

  it("approaches its goal critically damped: no overshoot, even over a slow frame", () => {
    for (const dt of [1 / 60, 0.1, 1]) {
      let [x, v] = [1, 0];
      for (let t = 0; t < 4; t += dt) {
        [x, v] = criticallyDamped(x, v, 2, 4, dt);
        expect(x).toBeLessThanOrEqual(2);
      }
      expect(x).toBeGreaterThan(1.999);
    }
  });

  it("does not back off for a doll it is not given (one held farther than FIT_MAX_TARGET_M)", () => {
    const c = camera();
    const target = frameCamera(c, HEAD_OVER_BASE.clone(), new THREE.Vector3(1.09, 0, 0.17));
    const k = new KeepInView();
    k.reset(c.position.distanceTo(target));
    expect(k.step(c, target, [], 0.1)).toBeNull();
    expect(FIT_MAX_TARGET_M).toBeGreaterThan(1.1); // the library's dolls (0.8–1.0 m from the eyes) are held
  });
});

/**
 * A library scenario as the viewer follows it at 60 frames a second: framed at the first frame, the wagon follower
 * moving the camera, the keep-in-view framing backing it off. The fraction of frames in which the doll and the head
 * show (on the canvas, in front, under no panel), and the camera's last distance over the framed one.
 */
function watch(name: string) {
  const s = libraryScenario(name);
  const c = camera(), follower = new WagonFollower(), fit = new KeepInView();
  let target: THREE.Vector3 | undefined, framed = 0, doll = 0, head = 0, n = 0;
  for (const t of frameTimes(s.durationS, 60)) {
    const b = at(s.base, t);
    const h = HEAD_OVER_BASE.clone().add(new THREE.Vector3(...b)), p = new THREE.Vector3(...at(s.target, t));
    if (!target) {
      target = frameCamera(c, h, p);
      framed = c.position.distanceTo(target);
      follower.reset(b, t);
      fit.reset(framed);
      continue;
    }
    const [dx, dy, dz] = follower.update(b, t);
    c.position.add(new THREE.Vector3(dx, dy, dz));
    target.add(new THREE.Vector3(dx, dy, dz));
    const a = follower.anchor!, shift = new THREE.Vector3(a[0] - b[0], a[1] - b[1], 0);
    const d = fit.step(c, target, h.distanceTo(p) <= FIT_MAX_TARGET_M ? [h.clone().add(shift), p.clone().add(shift)] : [], 1 / 60);
    place(c, target, d ?? c.position.distanceTo(target));
    n += 1;
    if (shown(c, p)) doll += 1;
    if (shown(c, h)) head += 1;
  }
  return { doll: doll / n, head: head / n, backedOff: c.position.distanceTo(target!) / framed };
}

describe("the view on a long ride", () => {
  it("shows the head throughout wagon_braking and the doll in at least 93% of its frames", () => {
    const w = watch("wagon_braking"); // the hard lock with its 0.4 m offset showed the doll in 18%
    expect(w.head).toBe(1);
    expect(w.doll).toBeGreaterThan(0.93);
    expect(w.backedOff).toBeLessThanOrEqual(FIT_MAX_FACTOR + 1e-9);
  });

  it("shows doll_face's doll when it is raised 38° above the eye line", () => {
    const w = watch("doll_face");
    expect(w.head).toBe(1);
    expect(w.doll).toBeGreaterThan(0.98);
  });
});

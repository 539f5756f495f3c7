// The character in three.js, built from a Scene and posed by Frames: bodies and their geoms (thorax, vertebrae,
// skull, eyes), the 72 muscles as lines along their tendon paths (coloured by activation), the face (brows, lids,
// mouth on the skull, driven by the expression weights) and the doll. Everything lives in MuJoCo's world frame
// (x forward, y left, z up, metres); the camera's up is +z.
import * as THREE from "three";
import { Line2 } from "three/examples/jsm/lines/Line2.js";
import { LineGeometry } from "three/examples/jsm/lines/LineGeometry.js";
import { LineMaterial } from "three/examples/jsm/lines/LineMaterial.js";
import { GeomType, type Frame, type Geom, type Scene } from "../gen/neckhead/v1/sim_pb";
import { activationColor, toHex } from "../shared/colormap";
import { bodyPose, dequantizeActivations, tendonPaths } from "../shared/decode";
import { facePose, NEUTRAL_FACE, type FacePose } from "./face";

const BONE = new THREE.Color().setRGB(0.93, 0.89, 0.8, THREE.SRGBColorSpace);
const SKIN = new THREE.Color().setRGB(0.78, 0.6, 0.5, THREE.SRGBColorSpace);
const MOUTH = new THREE.Color().setRGB(0.45, 0.16, 0.16, THREE.SRGBColorSpace);
const LINE_WIDTH: Record<string, number> = { superficial: 3.2, intermediate: 2.6, deep: 2.1 };

export interface MuscleLine {
  name: string;
  layer: string;
  line: Line2;
  material: LineMaterial;
  /** The last drawn colour (sRGB "#rrggbb") and activation. */
  color: string;
  activation: number;
}

function q3(w: number, x: number, y: number, z: number): THREE.Quaternion {
  return new THREE.Quaternion(x, y, z, w);
}

function srgb(rgba: readonly number[] | undefined, fallback: THREE.Color): THREE.Color {
  if (!rgba || rgba.length < 3) return fallback.clone();
  return new THREE.Color().setRGB(rgba[0]!, rgba[1]!, rgba[2]!, THREE.SRGBColorSpace);
}

/** The three.js mesh of one geom, in its body's frame (undefined for a plane or an unknown type). */
export function geomMesh(g: Geom, scene: Scene, bone: boolean): THREE.Mesh | undefined {
  const s = g.size;
  let geometry: THREE.BufferGeometry;
  const scale = new THREE.Vector3(1, 1, 1);
  switch (g.type) {
    case GeomType.SPHERE:
      geometry = new THREE.SphereGeometry(s[0] ?? 0.01, 24, 16);
      break;
    case GeomType.ELLIPSOID:
      geometry = new THREE.SphereGeometry(1, 36, 24);
      scale.set(s[0] ?? 0.01, s[1] ?? s[0] ?? 0.01, s[2] ?? s[0] ?? 0.01);
      break;
    case GeomType.CAPSULE:
      geometry = new THREE.CapsuleGeometry(s[0] ?? 0.01, 2 * (s[1] ?? 0), 6, 16).rotateX(Math.PI / 2);
      break;
    case GeomType.CYLINDER:
      geometry = new THREE.CylinderGeometry(s[0] ?? 0.01, s[0] ?? 0.01, 2 * (s[1] ?? 0.001), 24).rotateX(Math.PI / 2);
      break;
    case GeomType.BOX:
      geometry = new THREE.BoxGeometry(2 * (s[0] ?? 0.01), 2 * (s[1] ?? 0.01), 2 * (s[2] ?? 0.01));
      break;
    case GeomType.MESH: {
      const m = scene.meshes[g.mesh];
      if (!m) return undefined;
      const v = new Float32Array(new Uint8Array(m.verticesF32).buffer);
      const f = new Uint32Array(new Uint8Array(m.facesU32).buffer);
      geometry = new THREE.BufferGeometry();
      geometry.setAttribute("position", new THREE.BufferAttribute(v, 3));
      geometry.setIndex(new THREE.BufferAttribute(f, 1));
      geometry.computeVertexNormals();
      break;
    }
    default:
      return undefined;
  }
  const rgba = g.rgba;
  const alpha = rgba.length >= 4 ? rgba[3]! : 1;
  const color = bone ? BONE.clone().lerp(srgb(rgba, BONE), 0.35) : srgb(rgba, BONE);
  const material = new THREE.MeshStandardMaterial({
    color,
    roughness: bone ? 0.62 : 0.45,
    metalness: 0.0,
    transparent: alpha < 0.999,
    opacity: alpha < 0.999 ? Math.max(alpha, bone ? 0.6 : 0.3) : 1,
    depthWrite: alpha >= 0.999,
    side: THREE.FrontSide,
  });
  const mesh = new THREE.Mesh(geometry, material);
  mesh.name = g.name;
  mesh.userData.sceneMesh = g.type === GeomType.MESH; // drawn from Scene.meshes (a third-party model's bones)
  mesh.scale.copy(scale);
  if (g.pos.length >= 3) mesh.position.set(g.pos[0]!, g.pos[1]!, g.pos[2]!);
  if (g.quat.length >= 4) mesh.quaternion.copy(q3(g.quat[0]!, g.quat[1]!, g.quat[2]!, g.quat[3]!));
  if (alpha < 0.999) mesh.renderOrder = 2;
  return mesh;
}

/** The doll: a little figure (body, head, arms) of the target's radius, and a larger invisible grab sphere. */
function makeDoll(radius: number): { group: THREE.Group; pick: THREE.Mesh } {
  const r = radius > 0 ? radius : 0.03;
  const group = new THREE.Group();
  group.name = "doll";
  const cloth = new THREE.MeshStandardMaterial({ color: new THREE.Color("#e8603c"), roughness: 0.5 });
  const face = new THREE.MeshStandardMaterial({ color: new THREE.Color("#ffd9b8"), roughness: 0.6 });
  const body = new THREE.Mesh(new THREE.CapsuleGeometry(0.45 * r, 0.7 * r, 4, 12).rotateX(Math.PI / 2), cloth);
  body.position.z = -0.35 * r;
  const head = new THREE.Mesh(new THREE.SphereGeometry(0.42 * r, 16, 12), face);
  head.position.z = 0.55 * r;
  const arms = new THREE.Mesh(new THREE.CapsuleGeometry(0.14 * r, 1.3 * r, 3, 8), cloth);
  arms.position.z = -0.05 * r;
  const pick = new THREE.Mesh(new THREE.SphereGeometry(1.5 * r, 12, 8),
    new THREE.MeshBasicMaterial({ visible: false }));
  pick.name = "doll-pick";
  group.add(body, head, arms, pick);
  return { group, pick };
}

export class Character {
  readonly root = new THREE.Group();
  readonly bodies: THREE.Group[] = [];
  readonly muscles: MuscleLine[] = [];
  readonly doll: THREE.Group;
  readonly dollPick: THREE.Mesh;
  skull: THREE.Mesh | undefined;
  base: THREE.Group | undefined;
  head: THREE.Group | undefined;
  private face: THREE.Group | undefined;
  private brows: THREE.Mesh[] = [];
  private lids: THREE.Mesh[] = [];
  private mouth: THREE.Mesh | undefined;
  private mouthOpen: THREE.Mesh | undefined;
  private lastFace: FacePose = { ...NEUTRAL_FACE, lidOpen: -1 };
  private mouthGeom: { x: number; z: number; w: number } | undefined;
  activations: Float32Array = new Float32Array(0);
  /** Layers hidden by the toggles. */
  private hidden = new Set<string>();

  constructor(readonly scene: Scene) {
    this.root.name = "character";
    const boneBodies = new Set<number>();
    scene.bodies.forEach((b, i) => {
      if (/^c\d|skull|vert|spine|atlas|axis/i.test(b.name)) boneBodies.add(i);
    });
    scene.bodies.forEach((b, i) => {
      const group = new THREE.Group();
      group.name = b.name;
      for (const g of b.geoms) {
        const mesh = geomMesh(g, scene, boneBodies.has(i));
        if (mesh) group.add(mesh);
      }
      this.root.add(group);
      this.bodies.push(group);
    });
    this.base = this.bodies[scene.baseBody];
    this.head = this.bodies[scene.headBody];
    this.skull = this.head?.children.find((c): c is THREE.Mesh => c instanceof THREE.Mesh);
    if (this.skull) this.skull.name = this.skull.name || "skull";

    for (const m of scene.muscles) {
      const geometry = new LineGeometry();
      geometry.setPositions([0, 0, 0, 0, 0, 0]);
      const material = new LineMaterial({ color: 0x440154, linewidth: LINE_WIDTH[m.layer] ?? 2.4, worldUnits: false });
      const line = new Line2(geometry, material);
      line.name = `muscle:${m.name}`;
      line.frustumCulled = false;
      line.renderOrder = 1;
      this.root.add(line);
      this.muscles.push({ name: m.name, layer: m.layer, line, material, color: "#440154", activation: 0 });
    }
    const doll = makeDoll(scene.target?.radiusM ?? 0.03);
    this.doll = doll.group;
    this.dollPick = doll.pick;
    const t = scene.target?.positionM ?? [];
    if (t.length >= 3) this.doll.position.set(t[0]!, t[1]!, t[2]!);
    this.root.add(this.doll);
  }

  setLayerVisible(layer: string, visible: boolean): void {
    if (visible) this.hidden.delete(layer);
    else this.hidden.add(layer);
    for (const m of this.muscles) m.line.visible = !this.hidden.has(m.layer);
  }

  /** Pose everything from a frame; `dragging` keeps the doll where the mouse holds it. */
  apply(frame: Frame, dragging: boolean): void {
    this.bodies.forEach((g, i) => {
      const p = bodyPose(frame, i);
      if (!p) return;
      g.position.set(p.pos[0], p.pos[1], p.pos[2]);
      g.quaternion.copy(q3(p.quat[0], p.quat[1], p.quat[2], p.quat[3]));
    });
    this.root.updateMatrixWorld(true);
    if (!this.face) this.buildFace();

    const n = this.muscles.length;
    const paths = tendonPaths(frame, n);
    try {
      this.activations = dequantizeActivations(frame.activationEncoding, frame.activations, n);
    } catch {
      // keep the last colours: a malformed field must not stop the drawing
    }
    for (let k = 0; k < n; k++) {
      const m = this.muscles[k]!;
      const path = paths[k]!;
      if (path.length >= 6) this.setPath(m.line, path);
      const a = this.activations[k] ?? 0;
      const rgb = activationColor(a);
      m.activation = a;
      m.color = toHex(rgb);
      m.material.color.setRGB(rgb[0], rgb[1], rgb[2], THREE.SRGBColorSpace);
    }
    if (!dragging && frame.targetM.length >= 3) {
      this.doll.position.set(frame.targetM[0]!, frame.targetM[1]!, frame.targetM[2]!);
    }
    this.applyFace(facePose(this.scene.face?.expressions ?? [], frame.faceWeights));
  }

  /** Write a path into the line's segment buffer in place when the point count is unchanged. */
  private setPath(line: Line2, path: Float32Array): void {
    const geometry = line.geometry as LineGeometry;
    const segs = path.length / 3 - 1;
    const start = geometry.getAttribute("instanceStart") as THREE.InterleavedBufferAttribute | undefined;
    if (start && start.data.array.length === segs * 6) {
      const arr = start.data.array as Float32Array;
      for (let s = 0; s < segs; s++) {
        for (let c = 0; c < 3; c++) {
          arr[6 * s + c] = path[3 * s + c]!;
          arr[6 * s + 3 + c] = path[3 * (s + 1) + c]!;
        }
      }
      start.data.needsUpdate = true;
      geometry.instanceCount = segs;
    } else {
      geometry.setPositions(path);
    }
  }

  /** The face, in the head body's frame, around where the eyes are at the first frame. */
  private buildFace(): void {
    const head = this.head;
    const eyes = (this.scene.eyes?.bodies ?? []).map((b) => this.bodies[b]).filter((g): g is THREE.Group => !!g);
    if (!head || eyes.length === 0) return;
    const r = this.scene.eyes?.radiusM || 0.012;
    const inv = head.matrixWorld.clone().invert();
    const local = eyes.map((e) => e.getWorldPosition(new THREE.Vector3()).applyMatrix4(inv));
    const face = new THREE.Group();
    face.name = "face";
    const skin = new THREE.MeshStandardMaterial({ color: SKIN, roughness: 0.55 });
    const browMat = new THREE.MeshStandardMaterial({ color: new THREE.Color("#5b4636"), roughness: 0.8 });
    for (const e of local) {
      // upper lid: a cap over the eye's top, turned about the head's lateral axis to open or close
      const lidGeom = new THREE.SphereGeometry(r * 1.14, 20, 10, 0, Math.PI * 2, 0, Math.PI / 2).rotateX(Math.PI / 2);
      const lid = new THREE.Mesh(lidGeom, skin);
      lid.position.copy(e);
      lid.name = "eyelid";
      // brow: a short bar above the eye
      const brow = new THREE.Mesh(new THREE.CapsuleGeometry(0.16 * r, 1.5 * r, 3, 8), browMat);
      brow.position.set(e.x + 0.55 * r, e.y, e.z + 1.75 * r);
      brow.userData.base = brow.position.clone();
      brow.userData.side = Math.sign(e.y) || 1;
      brow.name = "brow";
      face.add(lid, brow);
      this.lids.push(lid);
      this.brows.push(brow);
    }
    const mid = local.reduce((a, b) => a.add(b), new THREE.Vector3()).multiplyScalar(1 / local.length);
    const spread = local.length > 1 ? Math.abs(local[0]!.y - local[1]!.y) : 4 * r;
    this.mouthGeom = { x: mid.x + 0.6 * r, z: mid.z - 3.9 * r, w: 0.55 * spread };
    this.mouthOpen = new THREE.Mesh(new THREE.SphereGeometry(1, 16, 10),
      new THREE.MeshStandardMaterial({ color: new THREE.Color("#2a0d10"), roughness: 0.9 }));
    this.mouthOpen.position.set(this.mouthGeom.x - 0.002, 0, this.mouthGeom.z);
    this.mouthOpen.name = "mouth-open";
    face.add(this.mouthOpen);
    head.add(face);
    this.face = face;
  }

  private applyFace(p: FacePose): void {
    if (!this.face || !this.mouthGeom) return;
    const last = this.lastFace;
    const changed = Math.abs(p.browRaise - last.browRaise) + Math.abs(p.browTilt - last.browTilt) +
      Math.abs(p.lidOpen - last.lidOpen) + Math.abs(p.mouthCurve - last.mouthCurve) + Math.abs(p.mouthOpen - last.mouthOpen);
    if (changed < 0.01) return;
    const r = this.scene.eyes?.radiusM || 0.012;
    for (const lid of this.lids) lid.rotation.y = -0.75 + (1 - p.lidOpen) * 1.05;
    for (const brow of this.brows) {
      const base = brow.userData.base as THREE.Vector3;
      brow.position.set(base.x, base.y, base.z + p.browRaise * 0.8 * r);
      brow.rotation.x = (brow.userData.side as number) * p.browTilt;
    }
    if (Math.abs(p.mouthCurve - last.mouthCurve) > 0.02 || !this.mouth) {
      const { x, z, w } = this.mouthGeom;
      const curve = new THREE.QuadraticBezierCurve3(new THREE.Vector3(x, -w, z + p.mouthCurve * 0.9 * r),
        new THREE.Vector3(x + 0.2 * r, 0, z - p.mouthCurve * 0.9 * r), new THREE.Vector3(x, w, z + p.mouthCurve * 0.9 * r));
      const geometry = new THREE.TubeGeometry(curve, 16, 0.17 * r, 6, false);
      if (this.mouth) {
        this.mouth.geometry.dispose();
        this.mouth.geometry = geometry;
      } else {
        this.mouth = new THREE.Mesh(geometry, new THREE.MeshStandardMaterial({ color: MOUTH, roughness: 0.6 }));
        this.mouth.name = "mouth";
        this.face.add(this.mouth);
      }
    }
    if (this.mouthOpen) {
      const o = p.mouthOpen;
      this.mouthOpen.visible = o > 0.05;
      this.mouthOpen.scale.set(0.35 * r, 0.55 * r + 0.5 * o * r, 0.15 * r + 1.1 * o * r);
    }
    this.lastFace = { ...p };
  }

  /** The drawn base's world position (metres): the wagon's translation plus the base body's offset. */
  baseTranslation(): [number, number, number] {
    const p = (this.base ?? this.root).getWorldPosition(new THREE.Vector3());
    return [p.x, p.y, p.z];
  }

  /** The drawn base's world rotation (w, x, y, z). */
  baseQuat(): [number, number, number, number] {
    const q = new THREE.Quaternion();
    (this.base ?? this.root).getWorldQuaternion(q);
    return [q.w, q.x, q.y, q.z];
  }

  /** The head's centre for the camera: the skull geom's world position, else the head body's. */
  headCentre(): THREE.Vector3 {
    const obj = this.skull ?? this.head ?? this.root;
    return obj.getWorldPosition(new THREE.Vector3());
  }
}

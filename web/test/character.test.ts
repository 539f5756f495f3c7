import { create, toBinary } from "@bufbuild/protobuf";
import { describe, expect, it } from "vitest";
import { GeomType, ServerMessageSchema } from "../src/gen/neckhead/v1/sim_pb";
import { decodeServerMessage } from "../src/shared/decode";
import { geomMesh } from "../src/viewer/character";

/** A scene as the service sends a third-party model's (neck6d): a mesh geom whose data rides in Scene.meshes. */
function meshScene() {
  const vertices = new Float32Array([0, 0, 0, 0.1, 0, 0, 0, 0.1, 0, 0, 0, 0.1]);
  const faces = new Uint32Array([0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3]);
  const scene = {
    modelName: "neck6d",
    bodies: [
      { name: "world", parent: -1, geoms: [] },
      {
        name: "skull", parent: 0,
        geoms: [{ name: "skull_geom_1", type: GeomType.MESH, size: [0, 0, 0], pos: [0.01, 0, 0.02],
          quat: [1, 0, 0, 0], rgba: [1, 1, 1, 1], mesh: 0 }],
      },
    ],
    // an odd-length name first, so the byte fields sit at unaligned offsets of the decoded message
    meshes: [{ name: "skull_m", verticesF32: new Uint8Array(vertices.buffer), facesU32: new Uint8Array(faces.buffer) }],
  };
  const wire = toBinary(ServerMessageSchema, create(ServerMessageSchema, { kind: { case: "scene", value: scene } }));
  const msg = decodeServerMessage(wire);
  if (msg.kind.case !== "scene") throw new Error("not a scene");
  return { scene: msg.kind.value, vertices, faces };
}

describe("a third-party model's meshes", () => {
  it("draws a mesh geom from the vertices and faces carried in the scene", () => {
    const { scene, vertices, faces } = meshScene();
    const mesh = geomMesh(scene.bodies[1]!.geoms[0]!, scene, true);
    expect(mesh).toBeDefined();
    const position = mesh!.geometry.getAttribute("position");
    expect(position.count).toBe(4);
    expect(Array.from(position.array as Float32Array)).toEqual(Array.from(vertices));
    expect(Array.from(mesh!.geometry.getIndex()!.array)).toEqual(Array.from(faces));
    const [x, y, z] = mesh!.position.toArray();
    expect([x, y, z].map((v) => Math.round(v * 1e6) / 1e6)).toEqual([0.01, 0, 0.02]); // float32 on the wire
  });

  it("skips a mesh geom whose data the scene lacks", () => {
    const { scene } = meshScene();
    const geom = { ...scene.bodies[1]!.geoms[0]!, mesh: 5 };
    expect(geomMesh(geom, scene, true)).toBeUndefined();
  });
});

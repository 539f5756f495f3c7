import { create, fromBinary, toBinary } from "@bufbuild/protobuf";
import { describe, expect, it } from "vitest";
import { ClientMessageSchema, FrameSchema, ServerMessageSchema } from "../src/gen/neckhead/v1/sim_pb";
import { decodeServerMessage, encodeCommand } from "../src/shared/decode";
import { WagonFollower, specificForceG, wagonCommand, wagonLabel } from "../src/viewer/wagon";

describe("the wagon", () => {
  it("a frame carries the base translation, whether SetBase holds it, and the specific force", () => {
    const frame = create(FrameSchema, { seq: 7n, baseM: [0.1, -0.05, 0.02], baseLive: true, specificForceMS2: [0.5, 0, 9.81] });
    const bytes = toBinary(ServerMessageSchema, create(ServerMessageSchema, { kind: { case: "frame", value: frame } }));
    const msg = decodeServerMessage(bytes);
    if (msg.kind.case !== "frame") throw new Error("not a frame");
    const f = msg.kind.value;
    expect(f.baseM[0]).toBeCloseTo(0.1, 6);
    expect(f.baseM[1]).toBeCloseTo(-0.05, 6);
    expect(f.baseM[2]).toBeCloseTo(0.02, 6);
    expect(f.baseLive).toBe(true);
    expect(specificForceG(f.specificForceMS2)).toBeCloseTo(Math.hypot(0.5, 9.81) / 9.80665, 5);
  });

  it("the sliders' centimetres become SetBase in metres, with the command's seq", () => {
    const m = fromBinary(ClientMessageSchema, encodeCommand(5, wagonCommand(12, -3, 0)));
    expect(m.seq).toBe(5n);
    expect(m.command.case).toBe("setBase");
    if (m.command.case !== "setBase") return;
    const p = m.command.value.positionM;
    expect(p).toHaveLength(3);
    expect(p[0]).toBeCloseTo(0.12, 6);
    expect(p[1]).toBeCloseTo(-0.03, 6);
    expect(p[2]).toBe(0);
  });

  it("a slider value beyond the server's ±0.3 m (or not a number) is clamped before it is sent", () => {
    const c = wagonCommand(45, -80, Number.NaN);
    expect(c.case).toBe("setBase");
    if (c.case === "setBase") expect(c.value.positionM).toEqual([0.3, -0.3, 0]);
  });

  it("ReleaseBase encodes as its own command", () => {
    const m = fromBinary(ClientMessageSchema, encodeCommand(6, { case: "releaseBase", value: {} }));
    expect(m.command.case).toBe("releaseBase");
  });

  it("the readout names each axis in metres and reads a missing translation as a dash", () => {
    expect(wagonLabel([0.1, -0.05, 0.002])).toBe("0.10, −0.05, 0.00 m");
    expect(wagonLabel([-12.345, 0.3, -0.3])).toBe("−12.35, 0.30, −0.30 m");
    expect(wagonLabel([])).toBe("–");
    expect(wagonLabel([Number.NaN, 0, 0])).toBe("–");
    expect(specificForceG([])).toBeNaN();
  });
});

describe("the camera's wagon follower", () => {
  it("stays put while the base moves within its radius (bumps and sway are seen against a still view)", () => {
    const f = new WagonFollower(0.4);
    f.reset([0, 0, 0]);
    for (const z of [0.03, -0.03, 0.03]) expect(f.update([0, 0.07, z])).toEqual([0, 0, 0]);
    expect(f.anchor).toEqual([0, 0, 0]);
  });

  it("is dragged along a long ride, keeping the base at its radius", () => {
    const f = new WagonFollower(0.4);
    f.reset([0, 0, 0]);
    let moved = 0;
    for (let x = 0; x <= 9; x += 0.05) moved += f.update([x, 0, 0])[0];
    expect(moved).toBeCloseTo(9 - 0.4, 6);
    expect(f.anchor![0]).toBeCloseTo(8.6, 6);
    expect(f.update([8.9, 0, 0])).toEqual([0, 0, 0]); // braking back inside the radius moves nothing
  });

  it("starts from the first position it sees and ignores a non-finite one", () => {
    const f = new WagonFollower();
    expect(f.update([2, 0, 0])).toEqual([0, 0, 0]);
    expect(f.anchor).toEqual([2, 0, 0]);
    expect(f.update([Number.NaN, 0, 0])).toEqual([0, 0, 0]);
    expect(f.update([2, 0])).toEqual([0, 0, 0]);
  });
});

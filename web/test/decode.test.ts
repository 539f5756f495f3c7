import { create, toBinary } from "@bufbuild/protobuf";
import { describe, expect, it } from "vitest";
import {
  ActivationEncoding,
  ClientMessageSchema,
  FrameSchema,
  ServerMessageSchema,
} from "../src/gen/neckhead/v1/sim_pb";
import { fromBinary } from "@bufbuild/protobuf";
import { bodyPose, decodeServerMessage, dequantizeActivations, encodeCommand, halfToFloat, tendonPaths } from "../src/shared/decode";

/** float → IEEE half bits (round to nearest; enough for the test values). */
function floatToHalf(x: number): number {
  const f32 = new Float32Array([x]);
  const u = new Uint32Array(f32.buffer)[0]!;
  const sign = (u >>> 16) & 0x8000;
  const exp = ((u >>> 23) & 0xff) - 127 + 15;
  const mant = u & 0x7fffff;
  if (exp <= 0) return sign | Math.round((mant | 0x800000) / 2 ** (14 - exp));
  return sign | (exp << 10) | Math.round(mant / 8192);
}

describe("frame decoding", () => {
  it("decodes a binary ServerMessage frame with every field the viewer reads", () => {
    const frame = create(FrameSchema, {
      seq: 42n, simTimeS: 1.25, bodyPos: [0, 0, 0, 0.1, 0.2, 0.3], bodyQuat: [1, 0, 0, 0, 0.7071, 0, 0.7071, 0],
      tendonPoints: [0, 0, 0, 1, 1, 1, 2, 2, 2, 3, 3, 3, 4, 4, 4], tendonPointCounts: [2, 3],
      activationEncoding: ActivationEncoding.UINT8, activations: new Uint8Array([0, 255]),
      headYawDeg: 12.5, headErrorDeg: 3, controller: { requested: "sda", active: "reflex", fallback: true, reason: "timeout" },
    });
    const bytes = toBinary(ServerMessageSchema, create(ServerMessageSchema, { kind: { case: "frame", value: frame } }));
    const msg = decodeServerMessage(bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength));
    expect(msg.kind.case).toBe("frame");
    if (msg.kind.case !== "frame") return;
    const f = msg.kind.value;
    expect(f.seq).toBe(42n);
    expect(f.simTimeS).toBe(1.25);
    expect(f.headYawDeg).toBe(12.5);
    expect(f.controller?.fallback).toBe(true);
    expect(f.controller?.reason).toBe("timeout");
    const pose = bodyPose(f, 1)!;
    expect(pose.pos.map((v) => +v.toFixed(5))).toEqual([0.1, 0.2, 0.3]);
    expect(pose.quat[0]).toBeCloseTo(0.7071, 4);
    expect(bodyPose(f, 2)).toBeUndefined();
    const paths = tendonPaths(f, 2);
    expect(Array.from(paths[0]!)).toEqual([0, 0, 0, 1, 1, 1]);
    expect(Array.from(paths[1]!)).toEqual([2, 2, 2, 3, 3, 3, 4, 4, 4]);
  });

  it("tendon paths tolerate short point arrays (empty paths, never out of range)", () => {
    const f = create(FrameSchema, { tendonPoints: [0, 0, 0], tendonPointCounts: [2, 2] });
    const paths = tendonPaths(f, 3);
    expect(paths.map((p) => p.length)).toEqual([3, 0, 0]);
  });

  it("encodes commands with their seq, readable as a ClientMessage", () => {
    const bytes = encodeCommand(7, { case: "setShoulders", value: { pitchDeg: 20, rollDeg: -5 } });
    const m = fromBinary(ClientMessageSchema, bytes);
    expect(m.seq).toBe(7n);
    expect(m.command.case).toBe("setShoulders");
    if (m.command.case === "setShoulders") {
      expect(m.command.value.pitchDeg).toBe(20);
      expect(m.command.value.rollDeg).toBe(-5);
    }
  });
});

describe("activation dequantization", () => {
  it("uint8: byte / 255", () => {
    const a = dequantizeActivations(ActivationEncoding.UINT8, new Uint8Array([0, 51, 128, 255]), 4);
    expect(Array.from(a).map((v) => +v.toFixed(4))).toEqual([0, 0.2, +(128 / 255).toFixed(4), 1]);
  });

  it("float16 little-endian: exact for representable values, subnormals and zero", () => {
    const vals = [0, 1, 0.5, 0.25, 0.75, 0.1, 2 ** -20];
    const bytes = new Uint8Array(2 * vals.length);
    vals.forEach((v, k) => {
      const h = floatToHalf(v);
      bytes[2 * k] = h & 0xff;
      bytes[2 * k + 1] = h >> 8;
    });
    const a = dequantizeActivations(ActivationEncoding.FLOAT16, bytes, vals.length);
    expect(a[0]).toBe(0);
    expect(a[1]).toBe(1);
    expect(a[2]).toBe(0.5);
    expect(a[3]).toBe(0.25);
    expect(a[4]).toBe(0.75);
    expect(a[5]).toBeCloseTo(0.1, 3);
    expect(a[6]).toBeCloseTo(2 ** -20, 9);
  });

  it("halfToFloat: sign, infinity, NaN, largest normal", () => {
    expect(halfToFloat(0xbc00)).toBe(-1);
    expect(halfToFloat(0x7c00)).toBe(Infinity);
    expect(halfToFloat(0x7e00)).toBeNaN();
    expect(halfToFloat(0x7bff)).toBe(65504);
    expect(halfToFloat(0x0001)).toBe(2 ** -24);
  });

  it("an unspecified encoding is read from the byte count", () => {
    expect(Array.from(dequantizeActivations(ActivationEncoding.UNSPECIFIED, new Uint8Array([255, 0]), 2))).toEqual([1, 0]);
    const f16 = new Uint8Array([0x00, 0x3c, 0x00, 0x38]); // 1.0, 0.5
    expect(Array.from(dequantizeActivations(ActivationEncoding.UNSPECIFIED, f16, 2))).toEqual([1, 0.5]);
  });

  it("a byte count that fits neither the muscle count nor the encoding throws", () => {
    expect(() => dequantizeActivations(ActivationEncoding.UINT8, new Uint8Array(71), 72)).toThrow(/71 bytes for 72/);
    expect(() => dequantizeActivations(ActivationEncoding.FLOAT16, new Uint8Array(72), 72)).toThrow(/float16/);
  });
});

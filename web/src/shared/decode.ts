// Decoding the stream's messages and the compact fields of a Frame (activations, poses).
import { create, fromBinary, toBinary, type MessageInitShape } from "@bufbuild/protobuf";
import {
  ActivationEncoding,
  ClientMessageSchema,
  ServerMessageSchema,
  type Frame,
  type ServerMessage,
} from "../gen/neckhead/v1/sim_pb";

/** A command as the client writes it (plain objects for the nested messages). */
export type Command = NonNullable<MessageInitShape<typeof ClientMessageSchema>["command"]>;

/** One binary WebSocket message from the server. */
export function decodeServerMessage(data: ArrayBuffer | Uint8Array): ServerMessage {
  return fromBinary(ServerMessageSchema, data instanceof Uint8Array ? data : new Uint8Array(data));
}

/** One command, with its seq (> 0), as the binary WebSocket message the server reads. */
export function encodeCommand(seq: number, command: Command): Uint8Array {
  return toBinary(ClientMessageSchema, create(ClientMessageSchema, { seq: BigInt(seq), command }));
}

/** IEEE 754 half precision (a 16-bit pattern) to a number. */
export function halfToFloat(h: number): number {
  const sign = h & 0x8000 ? -1 : 1;
  const exp = (h >> 10) & 0x1f;
  const frac = h & 0x3ff;
  if (exp === 0) return sign * frac * 2 ** -24; // subnormal (and zero)
  if (exp === 0x1f) return frac ? NaN : sign * Infinity;
  return sign * (1 + frac / 1024) * 2 ** (exp - 15);
}

/**
 * A frame's activations as floats in [0, 1] (as sent: uint8 → byte / 255, float16 little-endian → its value).
 * `n` muscles are expected; an unspecified encoding is inferred from the byte count (n → uint8, 2n → float16).
 * Throws on a byte count that fits neither.
 */
export function dequantizeActivations(encoding: ActivationEncoding, bytes: Uint8Array, n: number): Float32Array {
  let enc = encoding;
  if (enc === ActivationEncoding.UNSPECIFIED) {
    enc = bytes.length === 2 * n && n > 0 ? ActivationEncoding.FLOAT16 : ActivationEncoding.UINT8;
  }
  const out = new Float32Array(n);
  if (enc === ActivationEncoding.UINT8) {
    if (bytes.length !== n) throw new Error(`activations: ${bytes.length} bytes for ${n} muscles (uint8)`);
    for (let k = 0; k < n; k++) out[k] = bytes[k]! / 255;
  } else if (enc === ActivationEncoding.FLOAT16) {
    if (bytes.length !== 2 * n) throw new Error(`activations: ${bytes.length} bytes for ${n} muscles (float16)`);
    for (let k = 0; k < n; k++) out[k] = halfToFloat(bytes[2 * k]! | (bytes[2 * k + 1]! << 8));
  } else {
    throw new Error(`activations: unknown encoding ${enc}`);
  }
  return out;
}

/** Muscle k's tendon path as [x, y, z, x, y, z, ...] (views into the frame's array; [] when absent). */
export function tendonPaths(frame: Frame, n: number): Float32Array[] {
  const pts = Float32Array.from(frame.tendonPoints);
  const counts = frame.tendonPointCounts;
  const paths: Float32Array[] = [];
  let offset = 0;
  for (let k = 0; k < n; k++) {
    const c = counts[k] ?? 0;
    const end = Math.min(pts.length, offset + 3 * c);
    paths.push(pts.subarray(offset, end));
    offset = end;
  }
  return paths;
}

/** Body b's pose from a frame: position (metres) and quaternion (w, x, y, z); undefined when the frame lacks it. */
export function bodyPose(frame: Frame, b: number): { pos: [number, number, number]; quat: [number, number, number, number] } | undefined {
  const p = frame.bodyPos, q = frame.bodyQuat;
  if (b < 0 || p.length < 3 * b + 3 || q.length < 4 * b + 4) return undefined;
  return {
    pos: [p[3 * b]!, p[3 * b + 1]!, p[3 * b + 2]!],
    quat: [q[4 * b]!, q[4 * b + 1]!, q[4 * b + 2]!, q[4 * b + 3]!],
  };
}

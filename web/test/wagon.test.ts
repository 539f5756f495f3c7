import { create, fromBinary, toBinary } from "@bufbuild/protobuf";
import { describe, expect, it } from "vitest";
import { ClientMessageSchema, FrameSchema, ServerMessageSchema } from "../src/gen/neckhead/v1/sim_pb";
import { decodeServerMessage, encodeCommand } from "../src/shared/decode";
import {
  FOLLOW_HOLD_S,
  WagonFollower,
  baseBlendS,
  driveBackNotice,
  specificForceG,
  wagonCommand,
  wagonLabel,
} from "../src/viewer/wagon";
import { at, frameTimes, libraryScenario } from "./scenario";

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

describe("the drive-back notice", () => {
  it("a slider touch near the base is a nudge: no notice", () => {
    expect(driveBackNotice([0.2, 0, 0], [0.3, 0, 0])).toBeNull();
    expect(driveBackNotice([0.9, 0.1, 0], [0.3, 0.3, 0])).toBeNull(); // 0.6 m: within the sliders' own span
  });

  it("after a long ride it says how far the wagon drives back and for about how long", () => {
    const text = driveBackNotice([9.0, 0, 0], [0.3, 0, 0]);
    expect(text).toContain("8.7 m back");
    expect(text).toContain("about 4 s"); // the server's rest-to-rest blend: √(5.7735 · 8.7 / 3) = 4.09 s
    expect(baseBlendS(8.7)).toBeCloseTo(Math.sqrt((5.7735 * 8.7) / 3), 9);
  });

  it("a short move still lasts the server's shortest blend, and a missing base says nothing", () => {
    expect(baseBlendS(0.01)).toBe(0.4);
    expect(driveBackNotice([], [0.3, 0, 0])).toBeNull();
    expect(driveBackNotice([Number.NaN, 0, 0], [0.3, 0, 0])).toBeNull();
  });
});

/** The follower fed the base of a library scenario at `hz` frames a second of sim time: its anchor per frame. */
function ride(name: string, hz = 60, follower = new WagonFollower()) {
  const s = libraryScenario(name);
  const times = frameTimes(s.durationS, hz);
  const base = times.map((t) => at(s.base, t));
  follower.reset(base[0]!, 0);
  const anchor = times.map((t, k) => {
    if (k > 0) follower.update(base[k]!, t);
    return [...follower.anchor!];
  });
  return { times, base, anchor, follower };
}

describe("the camera's wagon follower", () => {
  it("stays put while the base moves within its radius: wagon_bumps' bumps and a SetBase's 0.3 m", () => {
    const { anchor } = ride("wagon_bumps");
    expect(anchor.every((a) => a[0] === 0 && a[1] === 0 && a[2] === 0)).toBe(true);
    const f = new WagonFollower(0.4);
    f.reset([0, 0, 0], 0);
    for (let k = 1; k <= 60; k++) expect(f.update([0.3 * (k / 60), -0.2 * (k / 60), 0.3], k / 60)).toEqual([0, 0, 0]);
    expect(f.engaged).toBe(false);
  });

  it("on wagon_braking's rides it catches up within 1.6 s and then keeps the wagon where it was framed", () => {
    const { times, base, anchor } = ride("wagon_braking");
    const off = times.map((_, k) => Math.hypot(base[k]![0]! - anchor[k]![0]!, base[k]![1]! - anchor[k]![1]!));
    const engagedAt = times[off.findIndex((d) => d > 0.4)]!;
    expect(engagedAt).toBeLessThan(2);
    expect(Math.max(...off)).toBeLessThan(0.5); // the lead while catching up (the radius, then 1.5 m/s for 0.1 s)
    const after = off.filter((_, k) => times[k]! > engagedAt + 1.6);
    expect(Math.max(...after)).toBeLessThan(0.01); // through all three brakings and the starts after them
  });

  it("the camera's speed never steps: its acceleration stays within 20 m/s² (the hard lock read 50: 0 to 1.5 m/s in two frames)", () => {
    const { times, anchor } = ride("wagon_braking");
    const dt = times[1]!;
    let peak = 0;
    for (let k = 2; k < anchor.length; k++) {
      const acc = (anchor[k]![0]! - 2 * anchor[k - 1]![0]! + anchor[k - 2]![0]!) / (dt * dt);
      peak = Math.max(peak, Math.abs(acc));
    }
    expect(peak).toBeGreaterThan(3); // it does move: at least the wagon's own braking
    expect(peak).toBeLessThan(20); // the catch-up: 14 m/s² here (at most ω²·0.4 m + 2ω·1.5 m/s = 18.4 at ω = 4)
  });

  it("arrives on a wagon that has stopped and lets go once it has stood for FOLLOW_HOLD_S", () => {
    const f = new WagonFollower();
    f.reset([0, 0, 0], 0);
    let t = 0, x = 0;
    for (; t < 2; t += 1 / 60) f.update([(x = 1.5 * t), 0, 0], t); // cruising at 1.5 m/s, then a dead stop
    expect(f.engaged).toBe(true);
    let stopped = t;
    for (; t < stopped + FOLLOW_HOLD_S + 2; t += 1 / 60) f.update([x, 0, 0], t);
    expect(f.engaged).toBe(false);
    expect(Math.abs(f.anchor![0] - x)).toBeLessThan(0.005);
    const held = f.anchor![0];
    stopped = t;
    for (; t < stopped + 1; t += 1 / 60) expect(f.update([x + 0.3, 0, 0], t)).toEqual([0, 0, 0]); // still again
    expect(f.anchor![0]).toBe(held);
  });

  it("keeps the anchor where it is when the wagon is just standing between rides (wagon_braking's 3 s)", () => {
    const { times, follower } = ride("wagon_braking");
    expect(times.at(-1)).toBe(20);
    expect(follower.engaged).toBe(true); // its last stop stood 4 s of the 5 by 20 s: it rides on into the next lap
  });

  it("follows in sim time: at a 10 Hz stream and a 120 Hz one it catches up alike and then rides the same", () => {
    const slow = ride("wagon_braking", 10), fast = ride("wagon_braking", 120);
    for (let k = 0; k < slow.times.length; k++) {
      const j = Math.round(slow.times[k]! * 120);
      const d = Math.abs(slow.anchor[k]![0]! - fast.anchor[j]![0]!);
      // the slow stream sees the base leave the radius up to one frame (0.15 m of the ride) later
      expect(d).toBeLessThan(slow.times[k]! < 3.5 ? 0.15 : 0.01);
    }
  });

  it("a Reset (time back to 0, the base back from 9 m) carries the anchor back with it, framing kept", () => {
    const f = new WagonFollower();
    f.reset([0, 0, 0], 0);
    let t = 0;
    for (; t < 7; t += 1 / 60) f.update([1.5 * t, 0, 0], t);
    const before = f.anchor![0], base = 1.5 * (t - 1 / 60);
    const move = f.update([0, 0, 0], 0);
    expect(move[0]).toBeCloseTo(-base, 6);
    expect(f.anchor![0]).toBeCloseTo(before - base, 6);
  });

  it("stands while paused (frames at one sim time) and starts from the first position it sees", () => {
    const f = new WagonFollower();
    expect(f.update([2, 0, 0], 1)).toEqual([0, 0, 0]);
    expect(f.anchor).toEqual([2, 0, 0]);
    expect(f.update([2, 0, 0], 1)).toEqual([0, 0, 0]);
    expect(f.update([Number.NaN, 0, 0], 1.1)).toEqual([0, 0, 0]);
    expect(f.update([2, 0], 1.2)).toEqual([0, 0, 0]);
  });
});

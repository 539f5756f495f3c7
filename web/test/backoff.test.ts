import { describe, expect, it } from "vitest";
import { Backoff } from "../src/shared/backoff";
import { decodeServerMessage } from "../src/shared/decode";
import { SessionStream, type ConnectionState, type SocketLike } from "../src/shared/socket";
import { create, toBinary } from "@bufbuild/protobuf";
import { ClientMessageSchema, ServerMessageSchema } from "../src/gen/neckhead/v1/sim_pb";
import { fromBinary } from "@bufbuild/protobuf";

describe("reconnect backoff", () => {
  it("doubles from the initial delay up to the cap (no jitter)", () => {
    const b = new Backoff({ initialMs: 100, maxMs: 1000, jitter: 0 });
    expect([1, 2, 3, 4, 5, 6].map(() => b.next())).toEqual([100, 200, 400, 800, 1000, 1000]);
    expect(b.attempts).toBe(6);
  });

  it("starts over after a reset", () => {
    const b = new Backoff({ initialMs: 100, maxMs: 1000, jitter: 0 });
    b.next();
    b.next();
    b.reset();
    expect(b.next()).toBe(100);
  });

  it("jitters within ± the fraction, never above the cap", () => {
    const lo = new Backoff({ initialMs: 100, maxMs: 1000, jitter: 0.2, random: () => 0 });
    const hi = new Backoff({ initialMs: 100, maxMs: 1000, jitter: 0.2, random: () => 0.999999 });
    expect(lo.next()).toBeCloseTo(80, 6);
    expect(hi.next()).toBeCloseTo(120, 3);
    for (let k = 0; k < 10; k++) hi.next();
    expect(hi.next()).toBe(1000);
  });

  it("rejects nonsense settings", () => {
    expect(() => new Backoff({ initialMs: 0 })).toThrow();
    expect(() => new Backoff({ initialMs: 100, maxMs: 50 })).toThrow();
    expect(() => new Backoff({ jitter: 1 })).toThrow();
  });
});

class FakeSocket implements SocketLike {
  binaryType = "blob";
  readyState = 0;
  onopen: ((ev: unknown) => void) | null = null;
  onclose: ((ev: { code: number; reason: string }) => void) | null = null;
  onerror: ((ev: unknown) => void) | null = null;
  onmessage: ((ev: { data: unknown }) => void) | null = null;
  sent: Uint8Array[] = [];
  constructor(readonly url: string) {}
  send(data: Uint8Array): void {
    this.sent.push(data);
  }
  close(): void {
    this.readyState = 3;
  }
  open(): void {
    this.readyState = 1;
    this.onopen?.({});
  }
  drop(code = 1006): void {
    this.readyState = 3;
    this.onclose?.({ code, reason: "" });
  }
}

describe("session stream reconnect", () => {
  function harness() {
    const sockets: FakeSocket[] = [];
    const timers: { fn: () => void; ms: number }[] = [];
    const states: ConnectionState[] = [];
    const s = new SessionStream("ws://h/v1/sessions/abc/stream", {
      backoff: { initialMs: 100, maxMs: 800, jitter: 0 },
      connect: (u) => {
        const f = new FakeSocket(u);
        sockets.push(f);
        return f;
      },
      setTimeout: (fn, ms) => timers.push({ fn, ms }),
      clearTimeout: () => {},
    });
    s.onState = (st) => states.push(st);
    return { s, sockets, timers, states };
  }

  it("re-attaches to the same session URL with growing delays, and resets them once open", () => {
    const { s, sockets, timers, states } = harness();
    s.start();
    sockets[0]!.drop();
    expect(timers.map((t) => t.ms)).toEqual([100]);
    timers.shift()!.fn();
    sockets[1]!.drop();
    timers.shift()!.fn();
    sockets[2]!.drop();
    expect(timers.map((t) => t.ms)).toEqual([400]);
    timers.shift()!.fn();
    sockets[3]!.open();
    expect(s.connected).toBe(true);
    expect(sockets.map((k) => k.url)).toEqual(Array(4).fill("ws://h/v1/sessions/abc/stream"));
    sockets[3]!.drop();
    expect(timers.map((t) => t.ms)).toEqual([100]);
    expect(states.filter((x) => x.kind === "waiting").map((x) => (x as { delayMs: number }).delayMs)).toEqual([100, 200, 400, 100]);
  });

  it("does not reconnect after stop()", () => {
    const { s, sockets, timers } = harness();
    s.start();
    sockets[0]!.open();
    s.stop();
    sockets[0]!.drop();
    expect(timers).toHaveLength(0);
    expect(s.state.kind).toBe("closed");
  });

  it("numbers commands from 1, drops them while disconnected, and decodes server messages", () => {
    const { s, sockets } = harness();
    const got: string[] = [];
    s.onMessage = (m) => got.push(m.kind.case ?? "");
    s.start();
    expect(s.send({ case: "pause", value: {} })).toBe(0);
    sockets[0]!.open();
    expect(s.send({ case: "pause", value: {} })).toBe(1);
    expect(s.send({ case: "resume", value: {} })).toBe(2);
    const m = fromBinary(ClientMessageSchema, sockets[0]!.sent[1]!);
    expect(m.seq).toBe(2n);
    expect(m.command.case).toBe("resume");
    const bytes = toBinary(ServerMessageSchema, create(ServerMessageSchema, { kind: { case: "notice", value: { level: "info", message: "hi" } } }));
    sockets[0]!.onmessage?.({ data: bytes });
    expect(got).toEqual(["notice"]);
    expect(decodeServerMessage(bytes).kind.case).toBe("notice");
  });
});

describe("final close codes", () => {
  it("does not reconnect to a session the server says is gone (4404)", () => {
    const sockets: SocketLike[] = [];
    const timers: unknown[] = [];
    const s = new SessionStream("ws://h/x", {
      connect: () => {
        const f = new FakeSocket("ws://h/x");
        sockets.push(f);
        return f;
      },
      setTimeout: (fn) => timers.push(fn),
    });
    s.start();
    (sockets[0] as FakeSocket).open();
    sockets[0]!.onclose?.({ code: 4404, reason: "no session x" });
    expect(timers).toHaveLength(0);
    expect(s.state).toEqual({ kind: "closed", reason: "no session x" });
  });
});

// The session stream: one WebSocket of binary protobuf messages, reconnected with backoff (to the same session).
import type { ServerMessage } from "../gen/neckhead/v1/sim_pb";
import { Backoff, type BackoffOptions } from "./backoff";
import { decodeServerMessage, encodeCommand, type Command } from "./decode";

export type ConnectionState =
  | { kind: "connecting"; attempt: number }
  | { kind: "open" }
  | { kind: "waiting"; attempt: number; delayMs: number; reason: string }
  | { kind: "closed"; reason?: string };

/** What the socket needs from a WebSocket (the browser's, or a fake in the unit tests). */
export interface SocketLike {
  binaryType: string;
  readyState: number;
  onopen: ((ev: unknown) => void) | null;
  onclose: ((ev: { code: number; reason: string }) => void) | null;
  onerror: ((ev: unknown) => void) | null;
  onmessage: ((ev: { data: unknown }) => void) | null;
  send(data: Uint8Array): void;
  close(code?: number, reason?: string): void;
}

export interface StreamOptions {
  backoff?: BackoffOptions;
  /** Makes the WebSocket (default: the browser's). */
  connect?: (url: string) => SocketLike;
  /** Timers (default: the global ones); the unit tests pass fakes. */
  setTimeout?: (fn: () => void, ms: number) => unknown;
  clearTimeout?: (handle: unknown) => void;
}

const OPEN = 1;
/** Close codes after which the stream does not reconnect: 1008 policy (token, origin), 4404 no such session. */
export const FINAL_CLOSE_CODES = new Set([1008, 4403, 4404]);

export class SessionStream {
  onMessage: (msg: ServerMessage) => void = () => {};
  onState: (state: ConnectionState) => void = () => {};
  /** Messages that failed to decode (counted, reported once each). */
  onDecodeError: (err: unknown) => void = () => {};

  readonly backoff: Backoff;
  private ws: SocketLike | null = null;
  private timer: unknown = null;
  private stopped = false;
  private seq = 0;
  private attempt = 0;
  private readonly connectFn: (url: string) => SocketLike;
  private readonly setT: (fn: () => void, ms: number) => unknown;
  private readonly clearT: (handle: unknown) => void;
  state: ConnectionState = { kind: "closed" };

  constructor(readonly url: string, opts: StreamOptions = {}) {
    this.backoff = new Backoff(opts.backoff);
    this.connectFn = opts.connect ?? ((u) => new WebSocket(u) as unknown as SocketLike);
    this.setT = opts.setTimeout ?? ((fn, ms) => globalThis.setTimeout(fn, ms));
    this.clearT = opts.clearTimeout ?? ((h) => globalThis.clearTimeout(h as ReturnType<typeof setTimeout>));
  }

  start(): void {
    this.stopped = false;
    this.open();
  }

  /** Close for good (no reconnect). */
  stop(): void {
    this.stopped = true;
    if (this.timer !== null) this.clearT(this.timer);
    this.timer = null;
    const ws = this.ws;
    this.ws = null;
    if (ws) {
      ws.onclose = null;
      ws.close(1000, "client closed");
    }
    this.setState({ kind: "closed" });
  }

  get connected(): boolean {
    return this.ws !== null && this.ws.readyState === OPEN && this.state.kind === "open";
  }

  /** Send a command; returns its seq, or 0 when not connected (the command is dropped, not queued). */
  send(command: Command): number {
    if (!this.connected || !this.ws) return 0;
    this.seq += 1;
    this.ws.send(encodeCommand(this.seq, command));
    return this.seq;
  }

  private setState(s: ConnectionState): void {
    this.state = s;
    this.onState(s);
  }

  private open(): void {
    this.timer = null;
    this.attempt += 1;
    this.setState({ kind: "connecting", attempt: this.attempt });
    let ws: SocketLike;
    try {
      ws = this.connectFn(this.url);
    } catch (err) {
      this.retry(String(err));
      return;
    }
    ws.binaryType = "arraybuffer";
    this.ws = ws;
    ws.onopen = () => {
      this.backoff.reset();
      this.attempt = 0;
      this.setState({ kind: "open" });
    };
    ws.onmessage = (ev) => {
      const data = ev.data;
      if (!(data instanceof ArrayBuffer) && !(data instanceof Uint8Array)) return;
      let msg: ServerMessage;
      try {
        msg = decodeServerMessage(data);
      } catch (err) {
        this.onDecodeError(err);
        return;
      }
      this.onMessage(msg);
    };
    ws.onerror = () => {};
    ws.onclose = (ev) => {
      if (this.ws !== ws) return;
      this.ws = null;
      if (FINAL_CLOSE_CODES.has(ev.code)) {
        // the session is gone or we may not attach: retrying cannot help
        this.stopped = true;
        this.setState({ kind: "closed", reason: ev.reason || `closed (code ${ev.code})` });
        return;
      }
      this.retry(ev.reason || `closed (code ${ev.code})`);
    };
  }

  private retry(reason: string): void {
    if (this.stopped) return;
    const delayMs = this.backoff.next();
    this.setState({ kind: "waiting", attempt: this.attempt, delayMs, reason });
    this.timer = this.setT(() => this.open(), delayMs);
  }
}

// Reconnect delays: exponential from `initialMs` up to `maxMs`, each with ± `jitter` (a fraction) of randomness.

export interface BackoffOptions {
  initialMs?: number;
  maxMs?: number;
  factor?: number;
  jitter?: number;
  random?: () => number;
}

export class Backoff {
  readonly initialMs: number;
  readonly maxMs: number;
  readonly factor: number;
  readonly jitter: number;
  private readonly random: () => number;
  private attempt = 0;

  constructor(opts: BackoffOptions = {}) {
    this.initialMs = opts.initialMs ?? 250;
    this.maxMs = opts.maxMs ?? 5000;
    this.factor = opts.factor ?? 2;
    this.jitter = opts.jitter ?? 0.2;
    this.random = opts.random ?? Math.random;
    if (!(this.initialMs > 0 && this.maxMs >= this.initialMs && this.factor >= 1 && this.jitter >= 0 && this.jitter < 1)) {
      throw new Error("backoff: need 0 < initialMs <= maxMs, factor >= 1, 0 <= jitter < 1");
    }
  }

  /** How many delays were handed out since the last reset. */
  get attempts(): number {
    return this.attempt;
  }

  /** The next delay (ms): initial × factor^attempt, capped at max, jittered (never above max, never below 0). */
  next(): number {
    const base = Math.min(this.maxMs, this.initialMs * this.factor ** this.attempt);
    this.attempt += 1;
    const jittered = base * (1 + this.jitter * (2 * this.random() - 1));
    return Math.max(0, Math.min(this.maxMs, jittered));
  }

  /** After a successful connection: the next delay is the initial one again. */
  reset(): void {
    this.attempt = 0;
  }
}

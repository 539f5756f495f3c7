// The wagon (the shoulder base's translation): the controls' command and readout, and the camera's follower.
import type { Command } from "../shared/decode";

/** SetBase's range on the server: each coordinate within ±0.3 m (the sliders are in centimetres). */
export const WAGON_LIMIT_M = 0.3;
export const STANDARD_GRAVITY = 9.80665;

/** The SetBase command for the sliders' x, y, z in centimetres (clamped to the server's range). */
export function wagonCommand(xCm: number, yCm: number, zCm: number): Command {
  const m = (cm: number) => Math.min(WAGON_LIMIT_M, Math.max(-WAGON_LIMIT_M, (Number.isFinite(cm) ? cm : 0) / 100));
  return { case: "setBase", value: { positionM: [m(xCm), m(yCm), m(zCm)] } };
}

/**
 * "0.10, −0.05, 0.02 m" (x, y, z), or "–" when the frame has no base translation: short enough for one line of the
 * HUD even 10 m down a long ride.
 */
export function wagonLabel(baseM: readonly number[]): string {
  if (baseM.length < 3 || !baseM.every(Number.isFinite)) return "–";
  const f = (v: number) => (Math.abs(v) < 0.005 ? "0.00" : v.toFixed(2)).replace("-", "−");
  return `${f(baseM[0]!)}, ${f(baseM[1]!)}, ${f(baseM[2]!)} m`;
}

/** The specific force's magnitude in g (1.00 at rest), NaN when absent. */
export function specificForceG(sf: readonly number[]): number {
  if (sf.length < 3) return Number.NaN;
  return Math.hypot(sf[0]!, sf[1]!, sf[2]!) / STANDARD_GRAVITY;
}

/**
 * Keeps the wagon in view: an anchor that stays put while the base moves within `radiusM` of it (bumps, sway and
 * SetBase's ±0.3 m are seen against a still camera and floor) and is dragged along beyond it (wagon_braking
 * travels 9 m a lap). `update` returns how far the anchor moved, for the camera to move by as much.
 */
export class WagonFollower {
  anchor: [number, number, number] | undefined;

  constructor(readonly radiusM = 0.4) {}

  /** Start again from this base position (framing the view). */
  reset(base: readonly number[]): void {
    this.anchor = [base[0] ?? 0, base[1] ?? 0, base[2] ?? 0];
  }

  update(base: readonly number[]): [number, number, number] {
    if (base.length < 3 || !base.every(Number.isFinite)) return [0, 0, 0];
    if (!this.anchor) {
      this.reset(base);
      return [0, 0, 0];
    }
    const a = this.anchor;
    const d = [base[0]! - a[0], base[1]! - a[1], base[2]! - a[2]];
    const dist = Math.hypot(d[0]!, d[1]!, d[2]!);
    if (dist <= this.radiusM) return [0, 0, 0];
    const k = (dist - this.radiusM) / dist;
    const move: [number, number, number] = [d[0]! * k, d[1]! * k, d[2]! * k];
    this.anchor = [a[0] + move[0], a[1] + move[1], a[2] + move[2]];
    return move;
  }
}

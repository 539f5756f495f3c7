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

/** The server's SetBase peak acceleration (m/s²): a rest-to-rest quintic over d metres lasts √(5.77 d / 3) s. */
export const BASE_MAX_ACCEL_M_S2 = 3;
/** A SetBase drive this long (m) is no nudge: the viewer says where the wagon goes and for how long. */
export const DRIVE_BACK_NOTICE_M = 1;

/** How long the server's SetBase blend takes over `distanceM` from rest (its per-coordinate largest move). */
export function baseBlendS(distanceM: number): number {
  return Math.max(0.4, Math.sqrt((5.7735 * Math.max(0, distanceM)) / BASE_MAX_ACCEL_M_S2));
}

/**
 * The notice for a SetBase from where the base is (`baseM`) to the sliders' goal, or null for a nudge: after a long
 * ride (wagon_braking ends 9 m down the road) the sliders' ±30 cm are around where the ride started, so a 1 cm
 * touch sends the wagon back the whole way (about 4 s from 9 m), which nobody expects from a slider.
 */
export function driveBackNotice(baseM: readonly number[], goalM: readonly number[]): string | null {
  if (baseM.length < 3 || goalM.length < 3 || ![...baseM, ...goalM].every(Number.isFinite)) return null;
  const far = Math.max(...[0, 1, 2].map((k) => Math.abs(goalM[k]! - baseM[k]!)));
  if (far < DRIVE_BACK_NOTICE_M) return null;
  const dist = Math.hypot(goalM[0]! - baseM[0]!, goalM[1]! - baseM[1]!, goalM[2]! - baseM[2]!);
  return `The wagon drives ${dist.toFixed(1)} m back to the sliders' position (their ±30\u00a0cm are around where the ` +
    `ride started), about ${baseBlendS(far).toFixed(0)} s; Release wagon hands it back to the scenario.`;
}

/** The specific force's magnitude in g (1.00 at rest), NaN when absent. */
export function specificForceG(sf: readonly number[]): number {
  if (sf.length < 3) return Number.NaN;
  return Math.hypot(sf[0]!, sf[1]!, sf[2]!) / STANDARD_GRAVITY;
}

/** The longest sim-time step between two frames over which the follower reads the base's velocity (a 10 Hz
 * stream at 2× is 0.2 s); over a longer one, or when time goes back (a Reset), the base jumped. */
export const FOLLOW_MAX_STEP_S = 0.5;
/** How long the wagon must stand before the follower lets go (wagon_braking stands 3 s between its rides: the view
 * rides through them instead of catching up again at every start). */
export const FOLLOW_HOLD_S = 5;

/**
 * Keeps the wagon in view, on the road (x, y): the anchor stays put while the base moves within `radiusM` of it
 * (bumps, sway and SetBase's ±0.3 m are seen against a still camera and floor; up and down always are). When the
 * base goes beyond it (wagon_braking travels 9 m a lap), the anchor catches up with the base and then rides with
 * it: anchor = base − e, the offset e going from what it was (its rate from the camera at rest) to zero critically
 * damped at `omegaRadS`, e(t) = (e0 + (e0' + ωe0) t) e^(−ωt). So the camera's speed never steps (the hard lock this
 * replaces went from standing to the wagon's 1.5 m/s within two frames as the base reached the radius, and then kept the
 * wagon 0.4 m off its framed place, which put the doll out of view), and once caught up the view keeps the framing:
 * the wagon's braking shows as the floor sliding to a stop and the head's own nod, not as the character sliding
 * across the view. It lets go when the wagon has stood for FOLLOW_HOLD_S with the anchor on it. Time is the frames' sim time, so the
 * catch-up keeps pace with the drawn world at any time scale and stands while it is paused. `update` returns how
 * far the anchor moved, for the camera to move by as much.
 */
export class WagonFollower {
  anchor: [number, number, number] | undefined;
  /** Whether the anchor follows the base (it went beyond the radius; until the anchor arrives on it standing). */
  engaged = false;
  /** The offset base − anchor on the road (x, y), and its rate (m/s of sim time), while engaged. */
  private offset: [number, number] = [0, 0];
  private offsetRate: [number, number] = [0, 0];
  private last: { base: [number, number, number]; tS: number } | undefined;
  private standingS = 0;

  constructor(readonly radiusM = 0.4, readonly omegaRadS = 4, readonly arrivedM = 0.005) {}

  /** Start again from this base position (framing the view). */
  reset(base: readonly number[], tS = Number.NaN): void {
    const b: [number, number, number] = [base[0] ?? 0, base[1] ?? 0, base[2] ?? 0];
    this.anchor = [...b];
    this.engaged = false;
    this.offset = [0, 0];
    this.offsetRate = [0, 0];
    this.standingS = 0;
    this.last = { base: b, tS };
  }

  /** How far the base is from where the follower is taking the anchor (m; 0 once it has caught up). */
  get offsetM(): number {
    return Math.hypot(...this.offset);
  }

  /** The base at sim time `tS`: the anchor's move (m). */
  update(base: readonly number[], tS: number): [number, number, number] {
    if (base.length < 3 || !base.every(Number.isFinite)) return [0, 0, 0];
    const b: [number, number, number] = [base[0]!, base[1]!, base[2]!];
    const prev = this.last;
    if (!this.anchor || !prev) {
      this.reset(b, tS);
      return [0, 0, 0];
    }
    this.last = { base: b, tS };
    const a = this.anchor;
    const dt = tS - prev.tS;
    const stepped = dt > 0 && dt <= FOLLOW_MAX_STEP_S;
    // the base's velocity over the step; none across a jump (a Reset, a new scenario, a stalled stream)
    const vb: [number, number] = stepped ? [(b[0] - prev.base[0]) / dt, (b[1] - prev.base[1]) / dt] : [0, 0];
    if (!this.engaged) {
      if (!stepped && Math.hypot(b[0] - prev.base[0], b[1] - prev.base[1]) > this.radiusM) {
        // the base jumped: the anchor jumps with it (the view keeps its framing instead of swooping after it)
        const move: [number, number, number] = [b[0] - prev.base[0], b[1] - prev.base[1], 0];
        this.anchor = [a[0] + move[0], a[1] + move[1], a[2]];
        return move;
      }
      if (Math.hypot(b[0] - a[0], b[1] - a[1]) <= this.radiusM) return [0, 0, 0];
      // catch up from a standing camera: the offset's rate is the base's velocity
      this.engaged = true;
      this.offset = [prev.base[0] - a[0], prev.base[1] - a[1]];
      this.offsetRate = [...vb];
      this.standingS = 0;
    }
    if (stepped) {
      const w = this.omegaRadS, decay = Math.exp(-w * dt);
      for (const k of [0, 1] as const) {
        const e0 = this.offset[k], de0 = this.offsetRate[k], c = de0 + w * e0;
        this.offset[k] = (e0 + c * dt) * decay;
        this.offsetRate[k] = (de0 - w * c * dt) * decay;
      }
    }
    const next: [number, number, number] = [b[0] - this.offset[0], b[1] - this.offset[1], a[2]];
    const move: [number, number, number] = [next[0] - a[0], next[1] - a[1], 0];
    this.anchor = next;
    if (stepped) this.standingS = Math.hypot(...vb) < 0.01 ? this.standingS + dt : 0;
    const off = Math.hypot(...this.offset), rate = Math.hypot(...this.offsetRate);
    if (off < this.arrivedM && rate < 0.02 && this.standingS >= FOLLOW_HOLD_S) {
      this.engaged = false; // arrived on a wagon that stands: stand still again
      this.offset = [0, 0];
      this.offsetRate = [0, 0];
    }
    return move;
  }
}

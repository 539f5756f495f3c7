// The face's pose from the expression blend weights (FaceRig.expressions order): brows, eyelids and mouth.
// Pure numbers here (unit-tested); src/viewer/character.ts turns them into shapes on the skull.

export interface FacePose {
  /** Brow height offset, in eye radii (+ raised). */
  browRaise: number;
  /** Brow tilt, radians: + brings the inner ends down (a frown). */
  browTilt: number;
  /** Eyelid opening, 0 (shut) .. 1 (wide open); ~0.6 at rest. */
  lidOpen: number;
  /** Mouth corners, -1 (frown) .. +1 (smile). */
  mouthCurve: number;
  /** Mouth opening, 0 (closed) .. 1 (open, "oh"). */
  mouthOpen: number;
}

export const NEUTRAL_FACE: FacePose = { browRaise: 0, browTilt: 0, lidOpen: 0.62, mouthCurve: 0, mouthOpen: 0 };

const clamp = (x: number, lo: number, hi: number) => Math.min(hi, Math.max(lo, x));

/** The weight of an expression by name (0 when the rig has no such expression or the frame no weight). */
export function weightOf(names: readonly string[], weights: ArrayLike<number>, name: string): number {
  const k = names.indexOf(name);
  const w = k >= 0 && k < weights.length ? Number(weights[k]) : 0;
  return Number.isFinite(w) ? clamp(w, 0, 1) : 0;
}

/** Awe raises the brows, opens the eyes and the mouth; anger knits and lowers the brows, narrows the eyes and
 *  turns the mouth down; pleasure smiles with slightly narrowed eyes. Unknown expressions (neutral) add nothing. */
export function facePose(names: readonly string[], weights: ArrayLike<number>): FacePose {
  const awe = weightOf(names, weights, "awe");
  const anger = weightOf(names, weights, "anger");
  const pleasure = weightOf(names, weights, "pleasure");
  return {
    browRaise: 0.9 * awe - 0.45 * anger,
    browTilt: 0.5 * anger,
    lidOpen: clamp(NEUTRAL_FACE.lidOpen + 0.38 * awe - 0.35 * anger - 0.22 * pleasure, 0.08, 1),
    mouthCurve: clamp(pleasure - 0.85 * anger, -1, 1),
    mouthOpen: clamp(awe, 0, 1),
  };
}

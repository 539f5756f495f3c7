"""Muscle tone τ ∈ [0, 1]: co-contraction in the null space of the moment balance (Lee & Terzopoulos 2006's tense
or relaxed neck, which the 2015 paper dropped).

The static optimization at tone τ is

    min ||a − τ·ā·1||²   s.t.   E a = r,   0 ≤ a ≤ 1

with ā = `TONE_ACTIVATION`, the background activation every muscle is drawn toward at full tone. Expanding the
cost, ||a||² − 2τā·1ᵀa + const: the Hessian is the same identity as at τ = 0 and only the linear term
f = −τā·1 is new, so τ = 0 *is* today's QP (f = 0, the same call, bit-identical activations), and the balance is
still an equality constraint of the QP: it holds at every τ exactly as at τ = 0 (to the solver's tolerance).

Where no bound is active the answer has a closed form that shows what tone does. With E⁺ the pseudo-inverse and
P = I − E⁺E the projector onto the null space of E (the activation patterns that make no net joint torque),

    a(τ) = E⁺r + τā·P·1 = a(0) + τā·P·1,

i.e. tone adds the uniform co-contraction τā·1 minus the part of it that would turn a joint; E·P = 0, so the
torque balance is untouched. 72 muscles against 24 balance rows (neck72) leave a 48-dimensional null space, and
the antagonist pairs of every level let most of the uniform pattern through. The bounds then keep a within
[0, 1], which the QP does exactly and the closed form does not.

Why it stiffens the neck: a Hill muscle's force is f = act·F0·FL(l)·FV(v) + passive, so its damping ∂f/∂v (and
its stiffness off the force-length plateau) grows with activation, and a background above zero leaves the stretch
reflex room to lower a muscle as well as to raise it (u is clipped at 0). `neckhead bench tone` measures the
effect: the peak head deflection after a standard push on the skull, the time to recover and the effort
(docs/model.md, docs/benchmarks.md).
"""

from __future__ import annotations

import math
from typing import Final

import numpy as np

from neckhead.errors import NeckheadError

TONE_ACTIVATION: Final = 0.6
"""ā: the background activation every muscle is drawn toward at tone 1. A design choice, measured in `bench tone`
(docs/model.md): 0.5 took the standard push's peak deflection to 0.51× of tone 0's, 0.6 to 0.46×."""


class ToneError(NeckheadError, ValueError):
    """A tone level outside [0, 1] or not a finite number."""


def check_tone(tone: float, what: str = "tone") -> float:
    """τ as a float in [0, 1]; ToneError naming `what` otherwise."""
    if isinstance(tone, bool) or not isinstance(tone, int | float):
        raise ToneError(f"{what} must be a number in [0, 1], got {tone!r}")
    value = float(tone)
    if not math.isfinite(value) or not 0.0 <= value <= 1.0:
        raise ToneError(f"{what} must be in [0, 1], got {tone!r}")
    return value


def tone_linear_term(tone: float, n_muscles: int, level: float = TONE_ACTIVATION) -> np.ndarray:
    """f = −τ·ā·1, the QP's linear term at tone τ (exactly zeros at τ = 0, so today's QP is unchanged)."""
    tone = check_tone(tone)
    if tone == 0.0:
        return np.zeros(n_muscles)
    return np.full(n_muscles, -tone * level)


def null_space_cocontraction(E: np.ndarray, tone: float, level: float = TONE_ACTIVATION) -> np.ndarray:
    """τā·P·1 with P = I − E⁺E: the activation that tone adds where no bound is active (the closed form above)."""
    tone = check_tone(tone)
    n = E.shape[1]
    ones = np.full(n, tone * level)
    out: np.ndarray = ones - np.linalg.pinv(E) @ (E @ ones)
    return out

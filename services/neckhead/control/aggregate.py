"""Closing the distribution gap: DAgger-style aggregation of closed-loop states (beyond the paper).

A network trained only on static pairs sees, in the loop, activations that carry the reflex correction and the
activation lag, which static data never shows (docs/architecture.md §5). Each round rolls the current model out on
randomized
scenarios (`random_scenario`, never the evaluation library), labels every visited state with the static optimum
of the desired pose (what the oracle would command), adds these rows to everything collected so far, and fine-tunes
the model on them mixed with static pairs (`neckhead.trainer.finetune.fine_tune_on_states`). The rounds, with their
rollout figures, are recorded in the final model card under `training.aggregation`.

Each round also rolls out `heldout_scenarios` more random scenarios (their own seeds) whose states are labelled
but never trained on, in that round or any later one: the fine-tuned model's MSE on them (`heldout_states_mse`) is
the round's honest figure; `states_mse` is the MSE on the states it was just trained on, kept beside it.

A network with a tone input is rolled out on scenarios with a tone: a random tone path by default, or, with
`tones`, one tone held through each scenario, the list cycled over the round's scenarios so that every tone gets
the same share of the states. `pushes_per_scenario` random pushes on the skull (`random_pushes`, via the loop's
step hook) take the head off its desired pose the way `bench tone`'s standard push does, so the states a network
must hold through a perturbation (activations carrying the reflex's response, a sudden egocentric error) are
labelled too, at the scenario's tone: what the oracle holds, co-contraction included.

Layout: RUN/ is the static run; round k writes RUN/aggregate/round-k/ (its model and its new states, states.npz:
the round's checkpoint, which `resume` reloads); the final model is also RUN/aggregated/.
"""

from __future__ import annotations

import json
import math
import shutil
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Final

import mujoco
import numpy as np

from neckhead.biomech.model import NeckModel
from neckhead.biomech.tone import check_tone
from neckhead.control.controllers import ControllerError, onnx_controller
from neckhead.control.evaluate import rollout_metrics
from neckhead.control.training_scenarios import random_scenario
from neckhead.errors import NeckheadError
from neckhead.modelcard.card import AggregationRound, read_card, validate_card, write_card
from neckhead.simulation.loop import ClosedLoop, LoopSettings
from neckhead.simulation.scenario import Scenario, scale_scenario

_SEED_STRIDE = 1_000
"""Seeds of round k: base + k * stride + j (training scenarios first, then the held-out ones)."""

PUSH_S: Final = 0.02
"""How long each random push's force acts: `bench tone`'s standard push (2 N·s over 20 ms)."""
PUSH_FIRST_S: Final = 0.5
"""No push before this (the rollout settles first), none in the last second (its response is rolled out too)."""
PUSH_SPACING_S: Final = 1.0
"""Each push gets a slot of at least this long (settings with more pushes than slots are refused)."""
PUSH_TRANSIENT_S: Final = 0.1
"""The states this soon after a push's onset are its transient (`push_state_weight`): the 2 N·s push's fast peak and
the activation lag, where a command error becomes the slow peak ~0.1 s later (docs/model.md, learned tone)."""
PUSH_FORWARD_SPREAD_DEG: Final = 20.0
"""A "forward" push (`push_forward_share`) is along +x, on the back of the head, within ± this in the plane."""


def random_pushes(
    seed: int, duration_s: float, count: int, impulse_ns: tuple[float, float], forward_share: float = 0.0
) -> list[tuple[float, np.ndarray]]:
    """`count` pushes (onset s, force N in the world frame) for one rollout, deterministic for a seed.

    [PUSH_FIRST_S, duration_s − 1 s] is cut into `count` equal slots and each push starts at a uniform time in the
    first half of its slot (so it has at least half a slot to be recovered from); its direction is uniform in the
    horizontal plane and its impulse uniform in `impulse_ns`, acting for PUSH_S. With `forward_share` > 0 each push
    is, with that probability, a forward one instead (+x within ±PUSH_FORWARD_SPREAD_DEG: `bench tone`'s standard
    push, the slow mode that tone must halve), with the same onset and impulse. Its own generators (seeded from
    `seed`), so the scenario of the same seed is unchanged.
    """
    if count == 0:
        return []
    rng = np.random.default_rng([seed, 23])
    aim = np.random.default_rng([seed, 29])  # which pushes are forward: its own draws, the others' stay as they were
    slot = (duration_s - 1.0 - PUSH_FIRST_S) / count
    pushes = []
    for k in range(count):
        t0 = PUSH_FIRST_S + slot * (k + 0.5 * float(rng.uniform()))
        angle = float(rng.uniform(0.0, 2.0 * np.pi))
        impulse = float(rng.uniform(*impulse_ns))
        if forward_share > 0.0 and float(aim.uniform()) < forward_share:
            angle = math.radians(float(aim.uniform(-PUSH_FORWARD_SPREAD_DEG, PUSH_FORWARD_SPREAD_DEG)))
        force = np.array([np.cos(angle), np.sin(angle), 0.0]) * (impulse / PUSH_S)
        pushes.append((round(t0, 4), force))
    return pushes


class _PushHook:
    """The loop's step hook: the force of a push on the head body during [t0, t0 + PUSH_S), zero otherwise."""

    def __init__(self, head_body_id: int, pushes: list[tuple[float, np.ndarray]], dt_s: float) -> None:
        self.head = head_body_id
        self.pushes = pushes
        self.eps = 0.25 * dt_s

    def __call__(self, d: mujoco.MjData, t_s: float) -> None:
        """After the step ending at t_s: set the force of the next step."""
        force = np.zeros(3)
        for t0, f in self.pushes:
            if t0 - self.eps <= t_s < t0 + PUSH_S - self.eps:
                force = f
        d.xfrc_applied[self.head, :3] = force


@dataclass(frozen=True)
class AggregateSettings:
    """How many rounds, how much experience per round, and how hard to fine-tune on it."""

    rounds: int = 2
    scenarios_per_round: int = 8
    scenario_duration_s: float = 12.0
    max_tilt_deg: float = 25.0
    epochs: int = 6
    lr: float = 5e-4
    static_fraction: float = 0.5
    seed: int = 0
    loop: LoopSettings = field(default_factory=LoopSettings)
    heldout_scenarios: int = 1
    """Scenarios per round rolled out and labelled for the held-out states MSE only (0: no held-out figure)."""
    range_factor: float = 1.0
    """The random scenarios shrunk by this about the model's eyes (`scale_scenario`): a registered model's
    `ModelRange.scenario_factor`, so a model with a smaller range is rolled out inside it."""
    wagon: bool = False
    """Random scenarios move the wagon too (base translation paths)."""
    edge_tilts: bool = False
    """Half of the random fixed tilts on the range's edge (random_scenario's edge_tilts)."""
    tones: tuple[float, ...] = ()
    """For a network with a tone input: scenario j of a round holds tones[j % len(tones)] throughout (a
    tone-balanced state mix) instead of a random tone path; empty: the random path. Refused for a network without."""
    pushes_per_scenario: int = 0
    """Random pushes on the skull in each rollout (`random_pushes`; 0: none, the rollouts as before)."""
    push_impulse_ns: tuple[float, float] = (1.0, 3.0)
    """The pushes' impulse range (N·s over PUSH_S); `bench tone`'s standard push is 2 N·s."""
    push_forward_share: float = 0.0
    """The share of pushes that are forward ones (`random_pushes`), the rest uniform in direction; 0: all uniform."""
    push_state_weight: float = 1.0
    """The fine-tune draws a state within PUSH_TRANSIENT_S after a push's onset this many times as often as any other
    (`state_weights`); 1: every state alike, as before."""

    def __post_init__(self) -> None:
        if not 0.0 < self.range_factor <= 1.0:
            raise ValueError(f"range_factor must be in (0, 1], got {self.range_factor}")
        if self.rounds < 1 or self.scenarios_per_round < 1 or self.epochs < 1:
            raise ValueError("rounds, scenarios_per_round and epochs must be >= 1")
        if self.heldout_scenarios < 0 or self.scenarios_per_round + self.heldout_scenarios > _SEED_STRIDE:
            raise ValueError(
                f"heldout_scenarios must be >= 0, and scenarios_per_round + heldout_scenarios at most {_SEED_STRIDE}"
            )
        if not 1.0 <= self.scenario_duration_s <= 600.0:
            raise ValueError(f"scenario_duration_s must be in [1, 600], got {self.scenario_duration_s}")
        if not 0.0 < self.lr < 1.0 or not 0.0 <= self.static_fraction < 1.0:
            raise ValueError("lr must be in (0, 1) and static_fraction in [0, 1)")
        for tone in self.tones:
            check_tone(tone, "each of tones")
        slots = int((self.scenario_duration_s - 1.0 - PUSH_FIRST_S) // PUSH_SPACING_S)
        if not isinstance(self.pushes_per_scenario, int) or not 0 <= self.pushes_per_scenario <= max(0, slots):
            raise ValueError(
                f"pushes_per_scenario must be an integer in [0, {max(0, slots)}] for {self.scenario_duration_s:g} s "
                f"scenarios (one per {PUSH_SPACING_S:g} s after {PUSH_FIRST_S:g} s, none in the last 1 s), "
                f"got {self.pushes_per_scenario!r}"
            )
        lo, hi = self.push_impulse_ns
        if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo <= hi <= 10.0):
            raise ValueError(
                f"push_impulse_ns must be (lo, hi) with 0 < lo <= hi <= 10 N·s, got {self.push_impulse_ns}"
            )
        if not (math.isfinite(self.push_forward_share) and 0.0 <= self.push_forward_share <= 1.0):
            raise ValueError(f"push_forward_share must be in [0, 1], got {self.push_forward_share}")
        if not (math.isfinite(self.push_state_weight) and 1.0 <= self.push_state_weight <= 100.0):
            raise ValueError(f"push_state_weight must be in [1, 100], got {self.push_state_weight}")

    def to_dict(self) -> dict[str, Any]:
        """JSON values (the model card records them): tuples as lists."""
        out: dict[str, Any] = json.loads(json.dumps(asdict(self)))
        return out


@dataclass
class AggregationResult:
    final_dir: Path
    rounds: list[AggregationRound]
    wall_s: float


def collect(
    model: NeckModel,
    model_dir: Path,
    seeds: list[int],
    settings: AggregateSettings,
    log: Callable[[str], None] | None = None,
    *,
    what: str = "rollout",
    require_states: bool = True,
) -> tuple[np.ndarray, np.ndarray, list[dict[str, Any]]]:
    """Roll the model out on one random scenario per seed; (inputs, labels, per-rollout figures).

    No states at all is a ControllerError, unless `require_states` is False: then (0, 0)-shaped arrays.
    """
    controller = onnx_controller(model_dir, model)
    loop = ClosedLoop(model, controller, settings.loop)  # one loop for all rollouts: run() resets it
    xs: list[np.ndarray] = []
    ys: list[np.ndarray] = []
    runs: list[dict[str, Any]] = []
    if settings.tones and not controller.takes_tone:
        raise ControllerError(f"{model_dir}: tones {list(settings.tones)} need a network with a tone input")
    for j, seed in enumerate(seeds):
        scenario = rollout_scenario(model, seed, j, settings, tone_input=controller.takes_tone)
        pushes = random_pushes(
            seed,
            scenario.duration_s,
            settings.pushes_per_scenario,
            settings.push_impulse_ns,
            settings.push_forward_share,
        )
        loop.step_hook = _PushHook(model.head_body_id, pushes, loop.settings.physics_dt_s) if pushes else None
        rollout = loop.run(scenario, label=True)
        if rollout.labels is not None and rollout.observations:
            n = min(len(rollout.observations), len(rollout.labels))
            xs.append(np.concatenate([controller.network_input(o) for o in rollout.observations[:n]]))
            ys.append(np.asarray(rollout.labels[:n], dtype=np.float32))
        met = rollout_metrics(rollout, scenario)
        runs.append(
            {
                "seed": seed,
                "head_error_rms_deg": met["head_error_deg"]["rms"],
                "collapsed": rollout.collapsed,
                "states": len(rollout.observations),
                **({"tone": settings.tones[j % len(settings.tones)]} if settings.tones else {}),
                **({"pushes": len(pushes)} if pushes else {}),
            }
        )
        if log is not None:
            log(
                f"  {what} {len(runs)}/{len(seeds)} (seed {seed}): head error RMS "
                f"{_fmt(met['head_error_deg']['rms'])} deg{', collapsed' if rollout.collapsed else ''}, "
                f"{len(rollout.observations)} states"
            )
    if not xs:
        if not require_states:
            return np.empty((0, 0), np.float32), np.empty((0, 0), np.float32), runs
        raise ControllerError("the rollouts visited no states")
    return np.concatenate(xs), np.concatenate(ys), runs


def state_weights(runs: list[dict[str, Any]], settings: AggregateSettings) -> np.ndarray:
    """Each collected state's sampling weight in the fine-tune, in `collect`'s order (`runs`: its per-rollout
    figures, or a recorded round's `rollouts`): `push_state_weight` for a state within PUSH_TRANSIENT_S after one of
    its rollout's push onsets, 1 otherwise.

    The onsets are `random_pushes` of the rollout's seed again (deterministic; they do not depend on the forward
    share), and a state's time is its tick's (tick k at k / control_hz s, as the loop observes it)."""
    tick_s = 1.0 / settings.loop.control_hz
    parts = []
    for run in runs:
        t = np.arange(run["states"]) * tick_s
        w = np.ones(run["states"])
        count = settings.pushes_per_scenario if run.get("pushes") else 0
        for onset, _force in random_pushes(run["seed"], settings.scenario_duration_s, count, settings.push_impulse_ns):
            w[(t >= onset - 1e-9) & (t < onset + PUSH_TRANSIENT_S - 1e-9)] = settings.push_state_weight
        parts.append(w)
    return np.concatenate(parts) if parts else np.ones(0)


def rollout_scenario(
    model: NeckModel, seed: int, index: int, settings: AggregateSettings, *, tone_input: bool
) -> Scenario:
    """Scenario `index` of a round (seed `seed`): the random scenario, its tone (a random path, or with `tones` the
    held tone tones[index % len]; none for a network without a tone input), scaled into the model's range."""
    held = bool(settings.tones) and tone_input
    scenario = random_scenario(
        seed,
        settings.scenario_duration_s,
        max_tilt_deg=settings.max_tilt_deg,
        tone=tone_input and not held,
        wagon=settings.wagon,
        edge_tilts=settings.edge_tilts,
    )
    if held:
        tone = settings.tones[index % len(settings.tones)]
        scenario = replace(scenario, tone_keys=np.array([[0.0, tone]]))
    if settings.range_factor != 1.0:
        scenario = scale_scenario(scenario, settings.range_factor, model.eye_midpoint_neutral_m)
    return scenario


class AggregationCancelledError(NeckheadError):
    """`should_stop` said stop: the rounds done so far are kept (RUN/aggregate/round-k) and a resume continues."""


STATES_FILE = "states.npz"
"""Round k's new (inputs, labels) rows, beside its model: what a resumed aggregation reloads instead of rolling the
rounds before it out again."""


def _comparable(settings: AggregateSettings) -> dict[str, Any]:
    """The settings a finished round depends on (everything but the number of rounds), as JSON gives them back."""
    out: dict[str, Any] = json.loads(json.dumps(settings.to_dict()))
    out.pop("rounds", None)
    return out


def _done_round(
    run_dir: Path, k: int, settings: AggregateSettings
) -> tuple[AggregationRound, np.ndarray, np.ndarray] | None:
    """Round k as an earlier attempt finished it (model, card with k rounds, its states, the same settings), or None."""
    out_dir = run_dir / "aggregate" / f"round-{k}"
    try:
        card = read_card(out_dir / "model.json")
        rounds = card["training"].get("aggregation") or []
        # a setting added since the round was recorded is there at its default
        recorded = {**_comparable(AggregateSettings()), **(card["training"].get("aggregation_settings") or {})}
        recorded.pop("rounds", None)
        if len(rounds) != k or recorded != _comparable(settings) or not (out_dir / "model.onnx").is_file():
            return None
        with np.load(out_dir / STATES_FILE) as z:
            x, y = np.asarray(z["x"]), np.asarray(z["y"])
    except Exception:  # not there, or half written by a killed attempt: the round runs again
        return None
    record: AggregationRound = rounds[-1]
    return record, x, y


def aggregate(
    run_dir: Path,
    data_url: str,
    model: NeckModel,
    settings: AggregateSettings,
    log: Callable[[str], None] = print,
    *,
    resume: bool = False,
    should_stop: Callable[[], bool] | None = None,
    on_round: Callable[[AggregationRound, bool], None] | None = None,
) -> AggregationResult:
    """Run the rounds after training; returns the final model directory (RUN/aggregated).

    Each finished round is a checkpoint: with `resume`, rounds an earlier attempt finished (same settings) are
    reloaded, not redone, so a resumed aggregation ends with the model an unbroken one would have. `should_stop` is
    asked after each round (AggregationCancelledError); `on_round(record, reloaded)` is told of each round.
    """
    t0 = time.perf_counter()
    current = run_dir
    all_x: list[np.ndarray] = []
    all_y: list[np.ndarray] = []
    all_w: list[np.ndarray] = []
    rounds: list[AggregationRound] = []
    for k in range(1, settings.rounds + 1):
        done = _done_round(run_dir, k, settings) if resume else None
        if done is not None:
            record, x, y = done
            all_x.append(x)
            all_y.append(y)
            all_w.append(state_weights(list(record["rollouts"]), settings))
            log(f"aggregate round {k}/{settings.rounds}: finished by an earlier attempt, reloaded")
        else:
            record, x, y = _round(run_dir, data_url, model, settings, k, current, all_x, all_y, all_w, log)
        rounds.append(record)
        if done is None:
            _record_rounds(run_dir / "aggregate" / f"round-{k}", rounds, settings)
        current = run_dir / "aggregate" / f"round-{k}"
        if on_round is not None:
            on_round(record, done is not None)
        if k < settings.rounds and should_stop is not None and should_stop():
            raise AggregationCancelledError(
                f"aggregation cancelled after round {k}/{settings.rounds}; resume continues with round {k + 1}"
            )
    final = run_dir / "aggregated"
    if final.exists():
        shutil.rmtree(final)
    final.mkdir()
    for name in ("model.onnx", "metrics.json"):
        if (current / name).is_file():
            shutil.copy2(current / name, final / name)
    card = read_card(current / "model.json")
    card["name"] = f"{run_dir.name}-aggregated"
    write_card(card, final / "model.json")
    return AggregationResult(final, rounds, time.perf_counter() - t0)


def _round(
    run_dir: Path,
    data_url: str,
    model: NeckModel,
    settings: AggregateSettings,
    k: int,
    current: Path,
    all_x: list[np.ndarray],
    all_y: list[np.ndarray],
    all_w: list[np.ndarray],
    log: Callable[[str], None],
) -> tuple[AggregationRound, np.ndarray, np.ndarray]:
    """Round k: roll `current` out, label, fine-tune on everything so far into RUN/aggregate/round-k."""
    from neckhead.trainer.finetune import fine_tune_on_states

    r0 = time.perf_counter()
    base = settings.seed * 100_003 + k * _SEED_STRIDE
    seeds = [base + j for j in range(settings.scenarios_per_round)]
    x, y, runs = collect(model, current, seeds, settings, log)
    all_x.append(x)
    all_y.append(y)
    all_w.append(state_weights(runs, settings))
    heldout_seeds = [base + settings.scenarios_per_round + j for j in range(settings.heldout_scenarios)]
    hx, hy, heldout_runs = (
        collect(model, current, heldout_seeds, settings, log, what="held-out rollout", require_states=False)
        if heldout_seeds
        else (np.empty((0, 0), np.float32), np.empty((0, 0), np.float32), [])
    )
    rollout_s = time.perf_counter() - r0
    out_dir = run_dir / "aggregate" / f"round-{k}"
    if out_dir.exists():
        shutil.rmtree(out_dir)
    result = fine_tune_on_states(
        current,
        data_url,
        np.concatenate(all_x),
        np.concatenate(all_y),
        out_dir,
        epochs=settings.epochs,
        lr=settings.lr,
        static_fraction=settings.static_fraction,
        heldout=(hx, hy) if len(hx) else None,
        weights=None if settings.push_state_weight == 1.0 else np.concatenate(all_w),
    )
    np.savez(out_dir / STATES_FILE, x=x, y=y)
    errors = [r["head_error_rms_deg"] for r in runs if r["head_error_rms_deg"] is not None]
    record: AggregationRound = {
        "round": k,
        "parent": str(current),
        "new_states": len(x),
        "total_states": sum(map(len, all_x)),
        "rollouts": runs,
        "rollout_head_error_rms_deg_mean": float(np.mean(errors)) if errors else None,
        "rollouts_collapsed": sum(r["collapsed"] for r in runs),
        "states_mse": result.metrics["states_mse"],
        "test_rmse": result.metrics["test_rmse"],
        "rollout_s": rollout_s,
        "finetune_s": time.perf_counter() - r0 - rollout_s,
        "heldout_states": len(hx),
        "heldout_states_mse": result.metrics.get("heldout_states_mse"),
        "heldout_rollouts": heldout_runs,
    }
    log(
        f"aggregate round {k}/{settings.rounds}: {len(x)} new states ({record['total_states']} in all), "
        f"rollout head error RMS {_fmt(record['rollout_head_error_rms_deg_mean'])} deg, "
        f"{record['rollouts_collapsed']} collapsed; fine-tuned: states MSE {_fmt_mse(record['states_mse'])} "
        f"train, {_fmt_mse(record['heldout_states_mse'])} held-out ({len(hx)} states), "
        f"static test RMSE {record['test_rmse']:.4f}"
    )
    return record, x, y


def _fmt(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.2f}"


def _fmt_mse(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.2e}"


def _record_rounds(model_dir: Path, rounds: list[AggregationRound], settings: AggregateSettings) -> None:
    """Write the rounds so far into the model card (`training.aggregation`, `training.aggregation_settings`)."""
    card = read_card(model_dir / "model.json")
    card["training"]["aggregation"] = rounds
    card["training"]["aggregation_settings"] = settings.to_dict()
    last = rounds[-1]
    card["metrics"]["aggregation_rounds"] = len(rounds)
    card["metrics"]["aggregation_states"] = last["total_states"]
    heldout_mse = last.get("heldout_states_mse")
    if heldout_mse is not None:
        card["metrics"]["aggregation_heldout_states_mse"] = heldout_mse
    validate_card(card)
    write_card(card, model_dir / "model.json")

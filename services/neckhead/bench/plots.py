"""Plots for benchmark JSON files (matplotlib, headless)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np


def plot_statics(result: dict[str, Any], arrays: dict[str, np.ndarray], poses_rad: np.ndarray, out: Path) -> None:
    """Left: feasibility over head yaw/pitch (infeasible poses marked). Right: hold drift, reflex on vs off."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.5))
    deg = np.degrees(poses_rad)
    ok = arrays["feasible"]
    ax1.scatter(deg[ok, 0], deg[ok, 1], s=1, c="0.7", label=f"feasible ({ok.sum()})")
    ax1.scatter(deg[~ok, 0], deg[~ok, 1], s=8, c="tab:red", label=f"infeasible or out of range ({(~ok).sum()})")
    ax1.set_xlabel("head yaw rel. shoulders (deg)")
    ax1.set_ylabel("head pitch rel. shoulders (deg)")
    ax1.set_title(
        f"{result['model']['model']}: static optimization, {result['statics']['samples_per_s']:.0f} samples/s"
    )
    ax1.legend(loc="lower left", fontsize=8)
    hold = result["hold"]
    for key, label, color in (
        ("open_loop_drifts_deg", "open loop", "tab:red"),
        ("reflex_drifts_deg", "stretch reflex", "tab:blue"),
    ):
        values = np.sort(np.maximum(np.asarray(hold[key]), 1e-6))
        ax2.plot(values, np.linspace(0, 1, len(values)), label=label, color=color)
    ax2.set_xscale("log")
    ax2.set_xlabel(f"head drift after {hold['duration_s']:g} s (deg, log)")
    ax2.set_ylabel("fraction of poses")
    ax2.set_title(f"hold after a {hold['kick_sigma_rad_s']:g} rad/s kick ({hold['poses']} poses)")
    ax2.axvline(0.05, color="0.5", ls=":", lw=1)
    ax2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def plot_datagen(result: dict[str, Any], timeline: list[tuple[float, int]], out: Path) -> None:
    """Left: poses committed over time on the farm vs the ideal raw rate. Right: throughput per configuration."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.5))
    t = np.array([p[0] for p in timeline])
    n = np.array([p[1] for p in timeline])
    farm = result["farm"]
    raw = result["raw"]
    ax1.plot(t, n / 1e6, label=f"farm ({farm['workers']} workers, Redis)", color="tab:blue")
    ax1.plot(
        [0, farm["ideal_s_at_parallel_raw_rate"]],
        [0, result["grid"]["n_poses"] / 1e6],
        ls="--",
        color="0.5",
        label=f"raw statics rate ({raw['parallel_poses_per_s']:,.0f}/s)",
    )
    ax1.set_xlabel("seconds since the first task was sent")
    ax1.set_ylabel("poses committed (millions)")
    ax1.set_title(f"{result['grid']['name']} grid: {farm['wall_s']:.1f} s, overhead x{farm['overhead_ratio']:.3f}")
    ax1.legend(fontsize=8)
    labels, rates = (
        ["raw, 1 proc", f"raw, {raw['parallel_processes']} procs"],
        [raw["serial_poses_per_s"], raw["parallel_poses_per_s"]],
    )
    labels.append(f"{result['grid']['name']}, Redis")
    rates.append(farm["poses_per_s"])
    scaling = result["scaling"]
    for key in ("workers_1", "workers_2"):
        labels.append(f"{scaling['grid']}, {scaling[key]['workers']} w")
        rates.append(scaling[key]["poses_per_s"])
    if "embedded" in result:
        labels.append(f"{scaling['grid']}, embedded")
        rates.append(result["embedded"]["poses_per_s"])
    ax2.barh(labels, np.array(rates) / 1e3, color="tab:blue")
    ax2.set_xlabel("thousand poses per second")
    ax2.set_title(f"speed-up 2 vs 1 workers x{scaling['speedup_2_vs_1']:.2f}")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def plot_fig4(result: dict[str, Any], out: Path) -> None:
    """Validation RMSE per fine-tuning epoch: solid = pretrained SdA, dashed = no pretraining, grey = shallow."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    cmap = plt.get_cmap("viridis")
    depths = sorted({c["depth"] for c in result["curves"] if c["arch"] == "sda"}) or [1]
    for c in result["curves"]:
        epochs = np.arange(1, len(c["val_rmse_per_epoch"]) + 1)
        if c["arch"] == "shallow":
            ax.plot(epochs, c["val_rmse_per_epoch"], color="0.5", lw=2, label=c["label"])
            continue
        color = cmap(depths.index(c["depth"]) / max(1, len(depths) - 1))
        ax.plot(epochs, c["val_rmse_per_epoch"], color=color, ls="-" if c["pretrained"] else "--", label=c["label"])
    ax.set_yscale("log")
    ax.set_xlabel("fine-tuning epoch")
    ax.set_ylabel("validation RMSE (activation)")
    ax.set_title("Fig. 4 re-run: depth and pretraining")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    fig.savefig(out.with_suffix(".svg"))
    plt.close(fig)


def plot_tone(result: dict[str, Any], series: dict[str, Any], out: Path) -> None:
    """Left: the skull's deflection after the standard push, one line per tone. Middle: peak deflection per push
    direction against tone, with the effort (mean activation while holding) on the right axis. Right: the head's
    pitch through each hold without a push (about its mean in the sway window), where a swaying controller shows.
    Each panel's legend sits below it, off the lines."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cfg = result["config"]
    labels = list(dict.fromkeys(r["controller"] for r in result["rows"]))
    controller = labels[0]
    holds = result.get("holds") or []
    fig, axes = plt.subplots(1, 3 if holds else 2, figsize=(17, 5.4) if holds else (11.5, 5.4))
    ax1, ax2 = axes[0], axes[1]
    cmap = plt.get_cmap("viridis")
    tones = cfg["tones"]
    for k, label in enumerate(labels):  # the oracle solid, a network dashed
        for i, tone in enumerate(tones):
            t, defl, _act = series[f"{label}|forward|{tone:g}"]
            ax1.plot(
                np.asarray(t) * 1e3,
                defl,
                color=cmap(i / max(1, len(tones) - 1)),
                ls="-" if k == 0 else "--",
                label=f"{label}, tone {tone:g}" if len(labels) > 1 else f"tone {tone:g}",
            )
    ax1.axhline(cfg["recover_deg"], color="0.5", ls=":", lw=1)
    ax1.set_xlim(-20, 600)
    ax1.set_xlabel("ms after the push's onset")
    ax1.set_ylabel("skull deflection from its pre-push pose (deg)")
    who = " / ".join(labels) if len(labels) > 1 else controller
    ax1.set_title(f"{who} + reflex: {cfg['impulse_ns']:g} N·s forward push in {cfg['push_s'] * 1e3:g} ms", fontsize=9)
    _legend_below(ax1, ax1.get_legend_handles_labels()[0], ncol=2 if len(labels) > 1 else 3)
    ax3 = ax2.twinx()
    for k, label in enumerate(labels):  # every controller: the first solid, the others dashed, as on the left
        rows = [r for r in result["rows"] if r["tone_keys"] and r["controller"] == label]
        who = f", {label}" if len(labels) > 1 else ""
        style = "-" if k == 0 else "--"
        for j, direction in enumerate(cfg["directions"]):
            pts = sorted((r["tone"], r["peak_deflection_deg"]) for r in rows if r["direction"] == direction)
            ax2.plot(
                [p[0] for p in pts],
                [p[1] for p in pts],
                "o" + style,
                color=f"C{j}",
                label=f"peak, {direction} push{who}",
            )
        effort = sorted((r["tone"], r["mean_activation_hold"]) for r in rows if r["direction"] == "forward")
        ax3.plot(
            [e[0] for e in effort],
            [e[1] for e in effort],
            "s" + (":" if k else "-."),
            color="0.4",
            label=f"effort{who}",
        )
    ax2.set_xlabel("muscle tone τ")
    ax2.set_ylabel("peak deflection (deg)")
    ax3.set_ylabel("mean activation while holding")
    ax2.set_ylim(bottom=0)
    ax3.set_ylim(0, 1)
    ratios = [r for r in result["acceptance"]["tone1_halves_peak_deflection"]["rows"] if r["ratio"]]
    each = ", ".join(f"{r['controller']} {r['ratio']:.2f}×" for r in ratios)
    ax2.set_title(f"tone 1 / tone 0 (forward): {each}" if ratios else "peak vs tone", fontsize=9)
    handles = ax2.get_legend_handles_labels()[0] + ax3.get_legend_handles_labels()[0]
    _legend_below(ax2, handles, ncol=2)
    if holds:
        _plot_holds(axes[2], result, series)
    fig.tight_layout()
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)


def _plot_holds(ax: Any, result: dict[str, Any], series: dict[str, Any]) -> None:
    """The tone plot's right panel: each hold's head pitch about its mean in its sway window, per controller, tone."""
    import matplotlib.pyplot as plt

    cfg, holds = result["config"], result["holds"]
    labels = list(dict.fromkeys(r["controller"] for r in holds))
    cmap = plt.get_cmap("viridis")
    tones = cfg["tones"]
    for k, label in enumerate(labels):
        for i, tone in enumerate(tones):
            key = f"{label}|hold|{tone:g}"
            if key not in series:
                continue
            t, head = (np.asarray(v) for v in series[key])
            window = t >= cfg["sway_from_s"] - 1e-9
            row = next(r for r in holds if r["controller"] == label and r["tone"] == tone)
            ax.plot(
                t[window],
                head[window, 1] - head[window, 1].mean(),
                color=cmap(i / max(1, len(tones) - 1)),
                ls="-" if k == 0 else "--",
                label=f"{label}, tone {tone:g}: {row['hold_sway_deg']:.2f}°"
                + (f" at {row['hold_sway_hz']:.1f} Hz" if row["hold_sway_hz"] else ""),
            )
    ax.set_xlabel("s into the hold (no push)")
    ax.set_ylabel("head pitch about its mean (deg)")
    ax.set_title("holding still: sway peak-to-peak", fontsize=9)
    _legend_below(ax, ax.get_legend_handles_labels()[0], ncol=2 if len(labels) > 1 else 3)


def _legend_below(ax: Any, handles: list[Any], ncol: int) -> None:
    """A legend under the axes (below its x label), so it covers none of the lines."""
    ax.legend(
        handles,
        [str(h.get_label()) for h in handles],
        fontsize=7,
        loc="upper center",
        bbox_to_anchor=(0.5, -0.14),
        ncol=ncol,
        frameon=False,
    )

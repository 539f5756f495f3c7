"""The API bench's figures per run, their median and spread over `repeat` runs, the targets judged on the median
(never the best run), and the plot."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from neckhead.bench.api.config import TARGETS, ApiBenchConfig
from neckhead.bench.report import check, spread

HEADLINES = tuple(TARGETS)


def figures(runs: dict[str, dict[str, Any]], two: dict[str, dict[str, Any]], cfg: ApiBenchConfig) -> dict[str, Any]:
    """One run's figures: `detail` (every phase's summary, as the JSON reports it), `headline` (the four targeted
    figures; None where the phase measured nothing) and the error conditions each headline needs."""
    big = cfg.big_batch
    open_rate = runs[f"open_{cfg.rate:g}_v1_json"]["summary"]
    closed = [runs[f"closed_{c}_v1_json"]["summary"] for c in cfg.connections]
    best = max(closed, key=lambda s: s["achieved_rps"])
    sustained = runs[f"open_{cfg.sustained_rate:g}_v1_json"]["summary"]
    b_json, b_bin, b_v1 = (runs[f"b{big}_{k}"]["summary"] for k in ("oip_json", "oip_binary", "v1_json"))

    def states(s: dict[str, Any]) -> float:
        return round(float(s["achieved_rps"]) * big, 1)

    batch: dict[str, dict[str, Any]] = {
        "threads_1": {
            "oip_json_states_per_s": states(b_json),
            "oip_binary_states_per_s": states(b_bin),
            "v1_json_states_per_s": states(b_v1),
            "runs": [b_json, b_bin, b_v1],
        }
    }
    if two:
        t_json, t_bin, t_v1 = (two[f"b{big}_{k}"]["summary"] for k in ("oip_json", "oip_binary", "v1_json"))
        batch["threads_2"] = {
            "oip_json_states_per_s": states(t_json),
            "oip_binary_states_per_s": states(t_bin),
            "v1_json_states_per_s": states(t_v1),
            "runs": [t_json, t_bin, t_v1],
            "open_rate_batch1": two[f"open_{cfg.rate:g}_v1_json"]["summary"],
        }
    best_binary_cfg = max(batch, key=lambda k: float(batch[k]["oip_binary_states_per_s"]))
    binary_rows = [s for k in batch for s in batch[k]["runs"][1:2]]
    # "max sustained": the closed-loop saturation rate with no error; the open loop at the target rate is reported
    # beside it (its latency shows how much headroom is left at that rate)
    sustained_ok = sustained["errors"] == 0
    errors = sum(r["summary"]["errors"] for r in [*runs.values(), *two.values()])
    detail = {
        "batch1_open_loop": open_rate,
        "batch1_closed_loop": closed,
        "batch1_closed_loop_oip_binary": runs["closed_4_oip_binary_b1"]["summary"],
        "batch1_closed_loop_sleeping_generator": runs["closed_4_v1_json_sleeping_generator"]["summary"],
        "max_rps": {
            "best_closed_loop": best,
            f"open_loop_{cfg.sustained_rate:g}": sustained,
            "no_errors_at_target_rate": sustained_ok,
        },
        f"batch{big}": batch,
    }
    best_binary = float(batch[best_binary_cfg]["oip_binary_states_per_s"])
    headline = {
        "batch1_p50_ms": open_rate.get("p50_ms"),
        "batch1_p99_ms": open_rate.get("p99_ms"),
        "max_rps": best["achieved_rps"] if best["requests"] else None,
        "batch256_states_per_s": best_binary if any(s["requests"] for s in binary_rows) else None,
    }
    clean = {
        "batch1_p50_ms": open_rate["errors"] == 0,
        "batch1_p99_ms": open_rate["errors"] == 0,
        "max_rps": best["errors"] == 0 and sustained_ok,
        "batch256_states_per_s": True,
    }
    return {
        "detail": detail,
        "headline": headline,
        "clean": clean,
        "errors": errors,
        "best_binary_cfg": best_binary_cfg,
    }


def headline_checks(per_run: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Each targeted figure over the runs: median, spread, target, and pass/fail on the median (`not measured` when
    no run measured it); a run with errors in the figure's phases fails it whatever its median."""
    out: dict[str, dict[str, Any]] = {}
    for name in HEADLINES:
        s = spread([r["headline"][name] for r in per_run])
        median, target = s["median"], TARGETS[name]
        clean = all(r["clean"][name] for r in per_run)
        lower_is_better = name.endswith("_ms")
        ok = None if median is None else clean and (median <= target if lower_is_better else median >= target)
        out[name] = check(
            ok,
            target=target,
            measured=median,
            judged_on="median",
            clean=clean,
            spread={k: s[k] for k in ("min", "p25", "p75", "max", "runs", "measured_runs")},
            per_run=s["values"],
        )
    return out


def verify_check(verify: dict[str, Any]) -> dict[str, Any]:
    flags = {k: v for k, v in verify.items() if k.endswith(("_equal", "_close"))}
    ok = None if any(v is None for v in flags.values()) or not flags else all(flags.values())
    return check(ok, target=True, measured=verify)


def judge(
    result: dict[str, Any],
    per_run: list[dict[str, Any]],
    raw1: dict[str, Any],
    raw2: dict[str, Any],
    cfg: ApiBenchConfig,
) -> None:
    """Add `overhead`, `repeat`, `pass` and `summary` to `result` (in place)."""
    big = cfg.big_batch
    batch = result[f"batch{big}"]
    checks = headline_checks(per_run)
    p50 = checks["batch1_p50_ms"]["measured"]
    result["overhead"] = {
        "batch1_http_p50_over_raw_p50": None if p50 is None else round(p50 / raw1["batch1_p50_ms"], 2),
        "batch1_http_p50_minus_raw_p50_ms": None if p50 is None else round(p50 - raw1["batch1_p50_ms"], 4),
        f"batch{big}_raw_over_binary_states_1_thread": round(
            raw1[f"batch{big}_states_per_s"] / max(1.0, batch["threads_1"]["oip_binary_states_per_s"]), 3
        ),
        f"batch{big}_raw_over_json_states_1_thread": round(
            raw1[f"batch{big}_states_per_s"] / max(1.0, batch["threads_1"]["oip_json_states_per_s"]), 3
        ),
    }
    if "threads_2" in batch:
        result["overhead"][f"batch{big}_raw_over_binary_states_2_threads"] = round(
            raw2[f"batch{big}_states_per_s"] / max(1.0, batch["threads_2"]["oip_binary_states_per_s"]), 3
        )
    errors = sum(r["errors"] for r in per_run)
    result["repeat"] = {
        "runs": cfg.repeat,
        "headline_per_run": [r["headline"] for r in per_run],
        "best_binary_config_per_run": [r["best_binary_cfg"] for r in per_run],
    }
    result["pass"] = {
        **checks,
        "no_errors": check(errors == 0, target=0, measured=errors),
        "answers_equal_raw_ort": verify_check(result["verify"]),
    }
    result["pass"]["batch256_states_per_s"]["config"] = per_run[0]["best_binary_cfg"]
    result["summary"] = {
        "runs": cfg.repeat,
        "batch1_p50_ms_at_rate": checks["batch1_p50_ms"]["measured"],
        "batch1_p99_ms_at_rate": checks["batch1_p99_ms"]["measured"],
        "rate": cfg.rate,
        "max_rps": checks["max_rps"]["measured"],
        "sustained_rps": result["max_rps"][f"open_loop_{cfg.sustained_rate:g}"]["achieved_rps"],
        "batch256_oip_json_states_per_s": batch["threads_1"]["oip_json_states_per_s"],
        "batch256_oip_binary_states_per_s": batch["threads_1"]["oip_binary_states_per_s"],
        "batch256_v1_json_states_per_s": batch["threads_1"]["v1_json_states_per_s"],
        "batch256_oip_binary_states_per_s_2_threads": batch.get("threads_2", {}).get("oip_binary_states_per_s"),
        "best_batch256_states_per_s": checks["batch256_states_per_s"]["measured"],
        "raw_ort_batch1_p50_ms": raw1["batch1_p50_ms"],
        "raw_ort_batch256_states_per_s": raw1[f"batch{big}_states_per_s"],
        "raw_ort_batch256_states_per_s_2_threads": raw2[f"batch{big}_states_per_s"],
        "http_overhead_ratio_batch1_p50": result["overhead"]["batch1_http_p50_over_raw_p50"],
        "passed": [k for k, v in result["pass"].items() if v["status"] == "pass"],
        "failed": [k for k, v in result["pass"].items() if v["status"] == "fail"],
        "not_measured": [k for k, v in result["pass"].items() if v["status"] == "not measured"],
    }


def plot_api(result: dict[str, Any], arrays: dict[str, np.ndarray], out: Path) -> None:
    """Left: batch-1 latency CDFs (open loop). Middle: batch-1 req/s. Right: batch-256 states/s vs raw ORT."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2, ax3) = plt.subplots(1, 3, figsize=(16, 4.8))
    rate, sustained_rate = result["config"]["rate"], result["config"]["sustained_rate"]
    for key, label in (("open_rate", f"{rate:g} req/s"), ("sustained", f"{sustained_rate:g} req/s")):
        lat = np.sort(arrays[key])
        if lat.size:
            ax1.plot(lat, np.arange(1, lat.size + 1) / lat.size, label=f"/v1 JSON, open loop {label}")
    raw = result["raw_ort"]["threads_1"]["batch1_p50_ms"]
    ax1.axvline(raw, color="k", ls=":", label=f"raw ONNX Runtime p50 {raw:.3f} ms")
    for name, value in (("p50 target", TARGETS["batch1_p50_ms"]), ("p99 target", TARGETS["batch1_p99_ms"])):
        ax1.axvline(value, color="r", ls="--", lw=0.8)
        ax1.text(value, 0.05, name, rotation=90, color="r", fontsize=8)
    ax1.set_xscale("log")
    ax1.set_xlabel("latency (ms)")
    ax1.set_ylabel("fraction of requests")
    ax1.set_title("batch 1 latency (one worker)")
    ax1.legend(fontsize=8, loc="lower right")

    closed = result["batch1_closed_loop"]
    labels = [f"{s['connections']} conn" for s in closed] + [
        "4 conn\nOIP bin",
        "4 conn\nsleeping gen",
        f"open\n{sustained_rate:g}/s",
    ]
    values = [s["achieved_rps"] for s in closed] + [
        result["batch1_closed_loop_oip_binary"]["achieved_rps"],
        result["batch1_closed_loop_sleeping_generator"]["achieved_rps"],
        result["max_rps"][f"open_loop_{sustained_rate:g}"]["achieved_rps"],
    ]
    ax2.bar(labels, values, color=["tab:blue"] * len(closed) + ["tab:purple", "tab:gray", "tab:cyan"])
    ax2.axhline(TARGETS["max_rps"], color="r", ls="--", lw=0.8, label="target")
    ax2.set_ylabel("requests/s")
    ax2.set_title("batch 1 throughput (/v1 JSON unless noted)")
    ax2.legend(fontsize=8)
    ax2.tick_params(axis="x", labelsize=8)

    big = result["config"]["big_batch"]
    batch = result[f"batch{big}"]
    names, vals, colors = [], [], []
    for key, color in (("threads_1", "tab:blue"), ("threads_2", "tab:orange")):
        if key in batch:
            for route in ("oip_json", "oip_binary", "v1_json"):
                names.append(f"{route}\n{key[-1]} thr")
                vals.append(batch[key][f"{route}_states_per_s"])
                colors.append(color)
    for key, color in (("threads_1", "tab:green"), ("threads_2", "tab:green")):
        names.append(f"raw ORT\n{key[-1]} thr")
        vals.append(result["raw_ort"][key][f"batch{big}_states_per_s"])
        colors.append(color)
    ax3.bar(names, vals, color=colors)
    ax3.axhline(TARGETS["batch256_states_per_s"], color="r", ls="--", lw=0.8, label="target")
    ax3.set_ylabel("states/s")
    ax3.set_title(f"batch {big} throughput")
    ax3.tick_params(axis="x", labelsize=7)
    ax3.legend(fontsize=8)
    fig.suptitle(
        f"neckhead inference API, {result['model']['name']} ({result['model']['arch']}), {result['machine']['cpu']}",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)

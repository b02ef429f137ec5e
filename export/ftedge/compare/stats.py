"""Latency statistics of the runs: per-stage percentiles, per-configuration summaries and
int8/fp32 ratios."""

from __future__ import annotations

from typing import Any

import numpy as np

from ftedge.compare.configs import Run, SETTINGS, STAGES


def pct(values: Any, q: float) -> float:
    """Nearest-rank percentile (the smallest value with at least q % of the values at or below it)."""
    v = np.asarray(values, dtype=float)
    return float(np.percentile(v, q, method="inverted_cdf")) if v.size else 0.0


def stage_stats(values: Any) -> dict[str, float]:
    v = np.asarray(values, dtype=float)
    if not v.size:
        return {"count": 0, "mean": 0.0, "p50": 0.0, "p95": 0.0, "p99": 0.0, "max": 0.0}
    return {"count": int(v.size), "mean": float(v.mean()), "p50": pct(v, 50), "p95": pct(v, 95),
            "p99": pct(v, 99), "max": float(v.max())}


def stage_values(runs: list[Run]) -> dict[str, list[float]]:
    """Per stage, every tracked frame's time over all the runs (ATM: only frames it ran on, as the
    runtime counts it)."""
    values: dict[str, list[float]] = {s: [] for s in STAGES}
    for run in runs:
        for f in run.frames:
            if f["state"] != "track":
                continue
            for s in STAGES:
                if s != "atm" or f["atm"]:
                    values[s].append(f["ms"].get(s, 0.0))  # no redetect stage before re-detection
    return values


def config_stats(runs: list[Run]) -> dict[str, Any]:
    """One configuration in one mode over all sequences: latency from the pooled per-frame
    values (not averaged percentiles), fps, drops, ATM duty, budget misses, memory, start-up."""
    values = stage_values(runs)
    lines = [f for r in runs for f in r.frames]
    tracked = sum(1 for f in lines if f["state"] == "track")
    atm_frames = sum(1 for f in lines if f["state"] == "track" and f["atm"])
    busy_s = sum(f["ms"]["wait"] + f["ms"]["compute"] for f in lines) / 1e3
    source_frames = sum(r.item.frames for r in runs)
    processed = sum(r.processed for r in runs)
    summaries = [r.summary for r in runs]
    startup = [s["startup_to_first_frame_ms"] for s in summaries]
    budget = runs[0].budget_ms
    over = sum(s["over_budget"] for s in summaries)
    return {
        "sequences": len(runs), "source_frames": source_frames, "processed_frames": processed,
        "lines": len(lines), "tracked_frames": tracked,
        "dropped_frames": source_frames - processed, "drop_rate": (source_frames - processed) / source_frames,
        "runtime_dropped": sum(s["dropped"] for s in summaries),
        "fps": processed / busy_s if busy_s > 0 else 0.0,
        "fps_wall": sum(s["frames"] for s in summaries) / sum(s["seconds"] for s in summaries),
        "atm_frames": atm_frames, "atm_duty": atm_frames / tracked if tracked else 0.0,
        "budget_ms": budget,
        "over_budget": over if budget is not None else None,
        "over_budget_rate": over / tracked if budget is not None and tracked else None,
        "atm_switches": sum(s["atm_switches"] for s in summaries),
        # re-detection (the runtime's summary counts; zeros when it is off)
        "redetect": {k: sum(s.get("redetect", {}).get(k, 0) for s in summaries)
                     for k in ("scans", "accepted", "scan_frames", "verifications")},
        "peak_rss_kb": max(s["peak_rss_kb"] for s in summaries),
        "startup_to_first_frame_ms": {"mean": float(np.mean(startup)), "p50": pct(startup, 50),
                                      "max": float(np.max(startup))},
        "threads": sorted({s["threads"] for s in summaries}),
        "onnxruntime": sorted({s["onnxruntime"] for s in summaries}),
        "graphs": sorted({f"{s['sra_graph']} + {s['atm_graph']}" for s in summaries}),
        "latency_ms": {s: stage_stats(v) for s, v in values.items()},
        "mean_ms_per_tracked_frame": {s: (sum(values[s]) / tracked if tracked else 0.0) for s in STAGES},
    }


def ratios(stats: dict[str, dict[str, Any]]) -> dict[str, dict[str, float]]:
    """int8 against fp32 for each ATM setting where both ran: speed-ups (fp32 time / int8 time)."""
    out = {}
    for setting in SETTINGS:
        a, b = stats.get(f"fp32-{setting}"), stats.get(f"int8-{setting}")
        if not a or not b:
            continue
        row = {}
        for stage, key in (("sra", "mean"), ("atm", "mean"), ("compute", "p50"), ("total", "p50"), ("total", "p95")):
            x, y = a["latency_ms"][stage][key], b["latency_ms"][stage][key]
            if x > 0 and y > 0:
                row[f"{stage}_{key}_speedup"] = x / y
        row["fps_ratio"] = b["fps"] / a["fps"] if a["fps"] else 0.0
        out[setting] = row
    return out

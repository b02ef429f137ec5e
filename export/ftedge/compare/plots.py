"""Plots of `python -m ftedge.compare`: end-to-end latency CDFs, per-stage latency bars and the
ATM duty cycle against the latency budget. PNG, matplotlib's Agg back-end, written atomically."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ftedge.atomic import atomic_path

BAR_STAGES = ("wait", "agc_crop", "sra", "atm", "redetect", "post")
COLOURS = {"wait": "#bbbbbb", "agc_crop": "#4c72b0", "sra": "#dd8452", "atm": "#55a868", "redetect": "#8172b3",
           "post": "#c44e52"}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> Path:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=100)
    _pyplot().close(fig)
    return path


def latency_cdf(per_panel: dict[str, dict[str, np.ndarray]], path: Path, frame_period_ms: dict[str, float | None],
                title: str = "end-to-end latency (capture to result), all frames pooled") -> Path:
    """One panel per feeding mode (or other grouping): the empirical CDF of each configuration's
    per-frame end-to-end times; a dashed line at the camera's frame period where there is one."""
    plt = _pyplot()
    panels = [(k, v) for k, v in per_panel.items() if v]
    fig, axes = plt.subplots(1, max(1, len(panels)), figsize=(6.5 * max(1, len(panels)), 4.6), squeeze=False)
    for ax, (panel, series) in zip(axes[0], panels):
        upper = 0.0
        colours: dict[str, int] = {}
        for label, values in series.items():
            v = np.sort(np.asarray(values, dtype=float))
            if not len(v):
                continue
            y = np.arange(1, len(v) + 1) / len(v)
            # one colour per ATM setting, solid for fp32, dashed for int8
            colour = colours.setdefault(label.split(" ", 1)[-1], len(colours))
            style = "--" if label.startswith("int8") else "-"
            ax.step(v, y, where="post", linestyle=style, color=f"C{colour % 10}",
                    label=f"{label} [p50 {np.percentile(v, 50, method='inverted_cdf'):.1f}]")
            upper = max(upper, float(np.percentile(v, 99.5, method="inverted_cdf")))
        period = frame_period_ms.get(panel)
        if period:
            ax.axvline(period, color="k", linestyle=":", linewidth=1)
            ax.text(period, 0.02, f" frame period {period:.0f} ms", fontsize=7, rotation=90, va="bottom")
            upper = max(upper, period * 1.05)
        ax.set_xlim(0, upper * 1.05 if upper else None)
        ax.set_ylim(0, 1.0)
        ax.set_xlabel("ms")
        ax.set_ylabel("fraction of frames at or below")
        ax.set_title(panel, fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    return _save(fig, path)


def stage_bars(per_panel: dict[str, dict[str, dict[str, float]]], path: Path) -> Path:
    """Stacked mean time per stage (ATM averaged over all tracked frames, so auto shows its
    saving) per configuration; one panel per feeding mode."""
    plt = _pyplot()
    panels = [(k, v) for k, v in per_panel.items() if v]
    fig, axes = plt.subplots(1, max(1, len(panels)), figsize=(6.5 * max(1, len(panels)), 4.6), squeeze=False)
    for ax, (panel, rows) in zip(axes[0], panels):
        labels = list(rows)
        left = np.zeros(len(labels))
        for stage in BAR_STAGES:
            widths = np.array([rows[label].get(stage, 0.0) for label in labels])
            ax.barh(labels, widths, left=left, color=COLOURS[stage], label=stage)
            left += widths
        ax.invert_yaxis()
        ax.set_xlabel("mean ms per tracked frame")
        ax.set_title(panel, fontsize=10)
        ax.grid(alpha=0.3, axis="x")
        ax.tick_params(axis="y", labelsize=7)
        ax.legend(fontsize=7, loc="lower right")
    fig.suptitle("where the time goes (mean per stage)", fontsize=11)
    fig.tight_layout()
    return _save(fig, path)


def atm_duty(points: dict[str, list[tuple[float, float, float]]], path: Path) -> Path:
    """ATM duty cycle and the share of frames over budget against the budget: one line per
    (mode, precision); points are (budget ms, duty, over-budget share)."""
    plt = _pyplot()
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2))
    colours: dict[str, int] = {}
    for label, pts in points.items():
        pts = sorted(pts)
        xs = [p[0] for p in pts]
        colour = f"C{colours.setdefault(label.replace('int8', 'fp32'), len(colours)) % 10}"
        style = "--s" if "int8" in label else "-o"
        left.plot(xs, [100 * p[1] for p in pts], style, color=colour, label=label)
        right.plot(xs, [100 * p[2] for p in pts], style, color=colour, label=label)
    left.set_ylabel("ATM duty cycle (% of tracked frames)")
    right.set_ylabel("frames over budget (%)")
    for ax in (left, right):
        ax.set_xlabel("latency budget (ms)")
        ax.set_ylim(0, 100)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("ATM auto: duty cycle and budget misses", fontsize=11)
    fig.tight_layout()
    return _save(fig, path)

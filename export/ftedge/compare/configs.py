"""What a comparison runs: the configurations (precision x SRA/ATM setting), feeding modes,
sources, and their parsing."""

from __future__ import annotations

import argparse
import fnmatch
from dataclasses import dataclass
from pathlib import Path
from typing import Any


from ftedge.datasets import Sequence


SCHEMA = "ftedge-compare-v1"
STAGES = ("wait", "agc_crop", "sra", "atm", "redetect", "post", "compute", "total")
PRECISIONS = ("fp32", "int8")
# name -> (--atm, budget level, --redetect): the paper's settings without re-detection, then
# re-detection with a fixed count of verifications per scan frame (the parity mode) and under a
# budget of 90 % of the frame period (verifications only in the time the frame has left)
SETTINGS = {"sra": ("off", None, "off"), "sra-atm": ("on", None, "off"), "auto-lo": ("auto", "lo", "off"),
            "auto-mid": ("auto", "mid", "off"), "auto-hi": ("auto", "hi", "off"),
            "sra-atm-rd": ("on", None, "on"), "auto-frame-rd": ("auto", "frame", "on")}
LEVEL_PERCENTILE = {"lo": 25, "mid": 50, "hi": 75}
LEVELS = (*LEVEL_PERCENTILE, "frame")
FRAME_BUDGET_SHARE = 0.9  # the "frame" budget: this share of the source's frame period
BASELINE = "fp32-sra-atm"
MODES = {"camera": "through the simulated V4L2 camera at the sequence's frame rate (drops and the "
                   "newest-frame policy included; a dropped frame keeps the previous box)",
         "file": "frames read from a Y4M file as fast as the runtime takes them (pure compute latency)"}
VITB_SETTINGS = ("sra", "sra-atm")
# Everything a report consists of in --out (removed when a new report does not make it).
REPORT_ENTRIES = ("results", "accuracy", "latency_cdf.png", "latency_stages.png", "atm_duty.png",
                  "vitb_latency_cdf.png", "report.json", "report.md")


class CompareError(Exception):
    """Bad input or a failed step, with a one-line message naming the thing and the fix."""


@dataclass(frozen=True)
class Config:
    precision: str
    setting: str

    @property
    def name(self) -> str:
        return f"{self.precision}-{self.setting}"

    @property
    def atm(self) -> str:
        return SETTINGS[self.setting][0]

    @property
    def level(self) -> str | None:
        return SETTINGS[self.setting][1]

    @property
    def redetect(self) -> str:
        return SETTINGS[self.setting][2]

    def label(self, budget_ms: float | None = None) -> str:
        if self.setting == "sra":
            return f"{self.precision} SRA"
        if self.setting == "sra-atm":
            return f"{self.precision} SRA+ATM"
        if self.setting == "sra-atm-rd":
            return f"{self.precision} SRA+ATM+RD"
        rd = " +RD" if self.redetect == "on" else ""
        return f"{self.precision} auto {self.level}{rd}" + (f" ({budget_ms:.1f} ms)" if budget_ms is not None else "")


# Setting-major order: each fp32 run is followed by its int8 twin.
ALL_CONFIGS = [Config(p, s) for s in SETTINGS for p in PRECISIONS]


@dataclass
class Item:
    """One source to run: a Y4M file, its first-frame box, how many frames to use and, when
    labelled, the (cut) sequence to score against."""
    name: str
    source: Path
    init_box: list[float]
    frames: int
    fps: float
    seq: Sequence
    labelled: bool


def parse_configs(text: str) -> list[Config]:
    names = [c.name for c in ALL_CONFIGS]
    chosen: set[str] = set()
    for token in (t.strip() for t in text.split(",")):
        if not token:
            continue
        hits = names if token == "all" else fnmatch.filter(names, token)
        if not hits:
            raise CompareError(f"unknown configuration {token!r}; choose from {', '.join(names)} "
                               "(comma-separated; 'all' or shell patterns such as 'int8-*' work)")
        chosen.update(hits)
    if not chosen:
        raise CompareError("--configs names no configuration; e.g. --configs fp32-sra-atm,int8-sra-atm")
    return [c for c in ALL_CONFIGS if c.name in chosen]


def parse_modes(text: str) -> list[str]:
    modes = [m.strip() for m in text.split(",") if m.strip()]
    bad = [m for m in modes if m not in MODES]
    if bad or not modes:
        raise CompareError(f"unknown feeding mode {bad[0] if bad else text!r}; choose camera, file or camera,file")
    return [m for m in MODES if m in modes]


def parse_budgets(text: str) -> dict[str, float]:
    try:
        values = sorted(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        values = []
    if not 1 <= len(values) <= 3 or any(v <= 0 for v in values):
        raise argparse.ArgumentTypeError(f"{text!r}: give one to three budgets in ms, e.g. 20,25,30")
    levels = {1: ("mid",), 2: ("lo", "hi"), 3: ("lo", "mid", "hi")}[len(values)]
    return dict(zip(levels, values))


@dataclass
class Run:
    item: Item
    config: Config
    mode: str
    budget_ms: float | None
    lines: list[dict[str, Any]]  # the runtime's per-frame JSON lines, as written
    summary: dict[str, Any]

    @property
    def frames(self) -> list[dict[str, Any]]:
        """The lines of source frames 0..N-1 (in camera mode the runtime may take one frame past
        a cut sequence's end before it stops; that one is left out of every statistic)."""
        return [f for f in self.lines if f["seq"] < self.item.frames]

    @property
    def processed(self) -> int:
        """Source frames the runtime handled (the others were dropped)."""
        return len({f["seq"] for f in self.frames})

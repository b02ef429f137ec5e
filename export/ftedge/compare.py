"""fp32 vs int8 through the C runtime: latency and accuracy in one run, on one machine.

  python -m ftedge.compare                                   # the full default (make compare)
  python -m ftedge.compare --limit 4 --frames 60             # a small subset
  python -m ftedge.compare --sequences test_0000,test_0004 --frames 60   # chosen sequences
  python -m ftedge.compare --data /data/AntiUAV410/test --no-vitb
  python -m ftedge.compare --y4m flight.y4m --init "310 200 12 9"      # a recording: latency only
  python -m ftedge.compare --configs 'fp32-sra-atm,int8-*' --modes file

Runs build/runtime/ftedge-runtime over the sequences (default: the fixed synthetic test split,
24 x 120 frames; Y4M copies cached under data/y4m/<split>) in each configuration:

  fp32-sra, int8-sra            SRA graph only (--atm off)
  fp32-sra-atm, int8-sra-atm    SRA + ATM on every frame (--atm on)
  fp32-auto-lo/-mid/-hi, int8-  ATM auto at three latency budgets measured in the same run

and in two feeding modes: "camera" (the simulated V4L2 camera at the sequence's frame rate:
the newest-frame policy drops frames when the runtime falls behind, and a dropped frame keeps
the previous box) and "file" (frames as fast as the runtime takes them: pure compute latency).
Within each sequence every configuration runs back to back, so machine drift hits them alike.

The budgets: the runtime runs ATM on a frame when the time from capture to the end of SRA plus
its ATM estimate (mean + 4 deviations), plus its [atm] hysteresis_ms (5 ms by default) when ATM was off on the frame
before, fits the budget; so a budget between the SRA-only and SRA+ATM medians would never run
it. Each mode first tracks the first sequence with fp32 SRA only and SRA + ATM; the budgets
are the 25th, 50th and 75th percentile of the time to the ATM decision plus the ATM estimate
plus half the hysteresis (aiming at ATM on about 1/4, 1/2, 3/4 of the frames). --budgets fixes
them instead.

Accuracy (AUC, P, Pnorm, SA, overall and per attribute, via ftedge.evaluate: the official
analysis code's conventions, docs/metrics.md) comes from the camera mode; latency from both.
The vitb preset (paper architecture; artifacts/vitb, random weights unless --vitb-model names
a trained export) is timed in file mode on a few hundred frames (the first sequence played
forwards and backwards), fp32 vs int8, SRA and SRA + ATM.

Writes --out (default results/compare): report.md, report.json (every number), latency_cdf.png,
latency_stages.png, atm_duty.png, vitb_latency_cdf.png, accuracy/<mode>/ (ftedge.evaluate's
report, success.png, precision.png) and results/<mode>/<config>/ (per sequence: the tracker's
result files, <seq>.json for the toolkit included, and the runtime's per-frame JSON lines).
Everything is made in a staging folder and moved into place at the end: a failed run leaves
the previous report as it was.
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from ftedge import compare_plots, machine, runtime
from ftedge.atomic import atomic_path, write_json
from ftedge.datasets import DatasetError, Sequence, first_frames
from ftedge.evaluate import ResultsError
from ftedge.evaluate import run as evaluate_run
from ftedge.manifest import ManifestError, load_manifest
from ftedge.synth.splits import SPLIT_VERSION, SPLITS
from ftedge.y4m import Y4mError, export_sequence, read_y4m, write_y4m

SCHEMA = "ftedge-compare-v1"
STAGES = ("wait", "agc_crop", "sra", "atm", "post", "compute", "total")
PRECISIONS = ("fp32", "int8")
# name -> (--atm, budget level)
SETTINGS = {"sra": ("off", None), "sra-atm": ("on", None), "auto-lo": ("auto", "lo"),
            "auto-mid": ("auto", "mid"), "auto-hi": ("auto", "hi")}
LEVEL_PERCENTILE = {"lo": 25, "mid": 50, "hi": 75}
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

    def label(self, budget_ms: float | None = None) -> str:
        if self.setting == "sra":
            return f"{self.precision} SRA"
        if self.setting == "sra-atm":
            return f"{self.precision} SRA+ATM"
        return f"{self.precision} auto {self.level}" + (f" ({budget_ms:.1f} ms)" if budget_ms is not None else "")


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


# ---------------------------------------------------------------------------------------------
# Input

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


def parse_box(text: str) -> list[float]:
    try:
        box = [float(v) for v in text.replace(",", " ").split()]
    except ValueError:
        box = []
    if len(box) != 4 or box[2] <= 0 or box[3] <= 0:
        raise argparse.ArgumentTypeError(f"{text!r}: give the target as \"x y w h\" with w, h > 0")
    return box


def parse_budgets(text: str) -> dict[str, float]:
    try:
        values = sorted(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        values = []
    if not 1 <= len(values) <= 3 or any(v <= 0 for v in values):
        raise argparse.ArgumentTypeError(f"{text!r}: give one to three budgets in ms, e.g. 20,25,30")
    levels = {1: ("mid",), 2: ("lo", "hi"), 3: ("lo", "mid", "hi")}[len(values)]
    return dict(zip(levels, values))


def check_model(model: Path, configs: list[Config], what: str = "model") -> dict[str, Any]:
    """The export's manifest; refuses int8 configurations when the export has no int8 graphs."""
    try:
        manifest = load_manifest(model)
    except ManifestError as err:
        raise CompareError(f"{what}: {err}") from None
    needs_int8 = [c.name for c in configs if c.precision == "int8"]
    if needs_int8:
        for role in ("sra", "atm"):
            variant = manifest.get("graphs", {}).get(role, {}).get("variants", {}).get("int8")
            if not variant or not (model / variant["file"]).is_file():
                raise CompareError(
                    f"{model}: no int8 {role} graph for {', '.join(needs_int8)}; run `make quantize` "
                    f"(or `python -m ftedge.calib.collect --model {model}` then `python -m ftedge.quantize "
                    f"--model {model}`), or leave the int8 configurations out (--configs 'fp32-*')")
    for role in ("sra", "atm"):
        variant = manifest.get("graphs", {}).get(role, {}).get("variants", {}).get("fp32")
        if not variant or not (model / variant["file"]).is_file():
            raise CompareError(f"{model}: the fp32 {role} graph is missing; re-run `make export`")
    return manifest


def has_int8(model: Path) -> bool:
    try:
        check_model(model, [Config("int8", "sra")])
        return True
    except CompareError:
        return False


def graph_sizes(model: Path, manifest: dict[str, Any]) -> dict[str, dict[str, int]]:
    sizes: dict[str, dict[str, int]] = {}
    for role in ("sra", "atm"):
        for precision, variant in manifest["graphs"][role]["variants"].items():
            path = model / variant["file"]
            if path.is_file():
                sizes.setdefault(role, {})[precision] = path.stat().st_size
    return sizes


def graph_ids(manifest: dict[str, Any]) -> dict[str, dict[str, str | None]]:
    """The manifest's SHA-256 of each graph variant: which graphs a report measured."""
    return {role: {p: v.get("sha256") for p, v in manifest["graphs"][role]["variants"].items()}
            for role in ("sra", "atm")}


def cached_y4m(seq: Sequence, cache: Path) -> Path:
    """The sequence as a Y4M file in the cache (written once; rewritten if its frame count changed)."""
    path, meta = cache / f"{seq.name}.y4m", cache / f"{seq.name}.json"
    try:
        if path.is_file() and json.loads(meta.read_text())["frames"] == len(seq):
            return path
    except (OSError, ValueError, KeyError):
        pass
    cache.mkdir(parents=True, exist_ok=True)
    return export_sequence(seq, cache)


def y4m_frames(path: Path) -> tuple[int, float]:
    """(frame count, fps) of a mono/mono16 Y4M file."""
    frames, fps = read_y4m(path)
    with path.open("rb") as f:
        header = f.readline()
    fields = {h[:1]: h[1:] for h in header.decode("ascii", "replace").split()[1:]}
    depth = 2 if fields.get("C") == "mono16" else 1
    frame_bytes = len(b"FRAME\n") + int(fields["W"]) * int(fields["H"]) * depth
    body = path.stat().st_size - len(header)
    if body % frame_bytes == 0:
        frames.close()
        count = body // frame_bytes
    else:  # FRAME lines with parameters: count them by reading
        count = sum(1 for _ in frames)
    if count < 2:
        raise CompareError(f"{path}: {count} frame(s); the runtime needs at least two (one to start on)")
    return count, fps


def load_items(args: argparse.Namespace) -> tuple[list[Item], dict[str, Any]]:
    from ftedge.track import load_sequences  # the tracker's sequence sources

    if args.y4m is not None:
        if not args.y4m.is_file():
            raise CompareError(f"{args.y4m}: no such file; record one with ftedge-runtime --record FILE")
        count, fps = y4m_frames(args.y4m)
        n = min(args.frames, count) if args.frames else count
        seq = Sequence(args.y4m.stem, [1] * n, [list(args.init)] * n, lambda: iter(()), [], fps)
        item = Item(args.y4m.stem, args.y4m.resolve(), list(args.init), n, fps, seq, labelled=False)
        return [item], {"kind": "y4m", "path": str(args.y4m), "frames_in_file": count, "labelled": False}
    split = args.split or "test"
    seqs = load_sequences(args.data, None if args.data else split, None if args.sequences else args.limit)
    if args.sequences:
        by_name = {s.name: s for s in seqs}
        unknown = [n for n in args.sequences if n not in by_name]
        if unknown:
            raise CompareError(f"--sequences: no sequence named {', '.join(unknown)} in the data "
                               f"(it has {', '.join(list(by_name)[:6])}{' ...' if len(by_name) > 6 else ''})")
        seqs = [by_name[n] for n in args.sequences]
    cache = args.cache / (args.data.name if args.data else split)
    items = []
    for seq in tqdm(seqs, desc="y4m cache", unit="seq", leave=False, disable=None):
        source = cached_y4m(seq, cache)
        short = first_frames(seq, args.frames)
        items.append(Item(seq.name, source.resolve(), list(seq.init_box), len(short), seq.fps, short, labelled=True))
    data = ({"kind": "dataset", "path": str(args.data)} if args.data else
            {"kind": "synthetic", "split": split, "split_version": SPLIT_VERSION})
    data.update(labelled=True, cache=str(cache))
    return items, data


# ---------------------------------------------------------------------------------------------
# Running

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


def run_one(build: Path, model: Path, item: Item, config: Config, mode: str, budget_ms: float | None,
            threads: int, frames: int | None = None, source: Path | None = None, where: str | None = None) -> Run:
    n = frames or item.frames
    where = where or f"{mode}/{config.name}/{item.name}"
    try:
        rr = runtime.run_runtime(build, model, source or item.source, item.init_box, n,
                                 precision=config.precision, atm=config.atm, budget_ms=budget_ms,
                                 camera_fps=item.fps if mode == "camera" else None, threads=threads,
                                 extra=["--frames", str(n)] if mode == "file" else None,
                                 timeout=max(600.0, 10.0 * n))
    except runtime.RuntimeRunError as err:
        last = [line for line in str(err).splitlines() if line.strip()][-1]
        raise CompareError(f"the C runtime failed on {where}: {last.strip()}") from None
    except subprocess.TimeoutExpired:
        raise CompareError(f"the C runtime timed out on {where}; "
                           "try fewer frames (--frames)") from None
    return Run(item, config, mode, budget_ms, rr.frames, rr.summary)


def save_run(run: Run, folder: Path) -> None:
    """Boxes in the tracker's results format (dropped frames keep the previous box), the
    runtime's per-frame JSON lines and its summary."""
    from ftedge.track import write_results

    folder.mkdir(parents=True, exist_ok=True)
    rr = runtime.RuntimeRun(run.lines, run.summary, "")
    try:
        results, times, _ = runtime.frame_results(rr, run.item.frames)
    except runtime.RuntimeRunError as err:
        raise CompareError(f"{run.mode}/{run.config.name}/{run.item.name}: {err}") from None
    write_results(folder, run.item.seq, results, times)
    with atomic_path(folder / f"{run.item.name}.jsonl") as tmp:
        tmp.write_text("".join(json.dumps(f) + "\n" for f in run.lines) + json.dumps({"summary": run.summary}) + "\n")
    write_json(folder / f"{run.item.name}_summary.json",
               dict(run.summary, sequence=run.item.name, source_frames=run.item.frames, processed_frames=run.processed))


def measure_budgets(build: Path, model: Path, item: Item, mode: str, threads: int, bar: tqdm) -> dict[str, Any]:
    """fp32 SRA only and SRA + ATM on the first sequence; budgets from the time to the ATM
    decision (capture to end of SRA) and the runtime's ATM estimate."""
    runs = {}
    for config in (Config("fp32", "sra"), Config("fp32", "sra-atm")):
        bar.set_postfix_str(f"budgets {mode} {config.name}")
        runs[config.setting] = run_one(build, model, item, config, mode, None, threads)
        bar.update(1)
    decision, medians = [], {}
    for setting, run in runs.items():
        tracked = [f for f in run.frames if f["state"] == "track"]
        decision += [f["ms"]["total"] - f["ms"]["atm"] - f["ms"]["post"] for f in tracked]
        medians[setting] = {k: pct([f["ms"][k] for f in tracked], 50) for k in ("total", "compute")}
    estimate = float(runs["sra-atm"].summary["atm_estimate_ms"])
    # the runtime's own [atm] hysteresis_ms (its summary says which it ran with): the extra room
    # ATM needs to come back on once off
    hysteresis = float(runs["sra-atm"].summary["hysteresis_ms"])
    quantiles = {level: pct(decision, p) for level, p in LEVEL_PERCENTILE.items()}
    budgets = {level: round(q + estimate + hysteresis / 2, 1) for level, q in quantiles.items()}
    return {"budgets_ms": budgets, "chosen_from": "measured", "sequence": item.name, "frames": item.frames,
            "fp32_sra_p50_ms": medians["sra"], "fp32_sra_atm_p50_ms": medians["sra-atm"],
            "atm_estimate_ms": estimate, "hysteresis_ms": hysteresis, "decision_time_percentiles_ms": quantiles,
            "runs": {s: r.summary for s, r in runs.items()}}


# ---------------------------------------------------------------------------------------------
# Statistics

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
                    values[s].append(f["ms"][s])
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


# ---------------------------------------------------------------------------------------------
# ViT-B (latency only)

def vitb_source(item: Item, frames: int, cache: Path) -> tuple[Path, int]:
    """A Y4M of `frames` frames: the item's frames forwards, backwards, forwards... (smooth
    motion, no jump back to the start). A recording is used as it is, up to `frames`."""
    if not item.labelled:
        return item.source, min(frames, item.frames) if frames else item.frames
    path = cache / f"{item.name}.pingpong{frames}.y4m"
    if path.is_file():
        return path, frames
    cache.mkdir(parents=True, exist_ok=True)
    stream, fps = read_y4m(item.source)
    base = list(stream)
    order = list(range(len(base))) + list(range(len(base) - 2, 0, -1))
    write_y4m(path, (base[order[i % len(order)]] for i in range(frames)), fps)
    return path, frames


def make_vitb_export(path: Path, bar_write: Any) -> str:
    """Exports vitb (random weights) to `path` if it has none, then calibrates on 2 val
    sequences (64 samples) and quantizes with 2 sensitivity trials: enough for timing."""
    from ftedge.calib.collect import main as collect_main
    from ftedge.export import main as export_main
    from ftedge.quantize import main as quantize_main

    steps = []
    if not (path / "manifest.json").is_file():
        bar_write(f"exporting vitb -> {path} (minutes)")
        if export_main(["--preset", "vitb", "--out", str(path)]) != 0:
            raise CompareError(f"exporting vitb to {path} failed (see above); try `make export PRESET=vitb`")
        steps.append(f"python -m ftedge.export --preset vitb --out {path}")
    if not has_int8(path):
        with tempfile.TemporaryDirectory(prefix="ftedge-vitb-calib-") as tmp:
            calib = Path(tmp) / "calib"
            bar_write("calibrating vitb (2 val sequences, 64 samples)")
            collect = ["--model", str(path), "--split", "val", "--limit", "2", "--count", "64", "--out", str(calib)]
            if collect_main(collect) != 0:
                raise CompareError(f"calibrating {path} failed (see above); try `make quantize PRESET=vitb`")
            bar_write("quantizing vitb (2 sensitivity trials)")
            quantize = ["--model", str(path), "--calib", str(calib), "--trials", "2"]
            if quantize_main(quantize) != 0:
                raise CompareError(f"quantizing {path} failed (see above); try `make quantize PRESET=vitb`")
        steps += ["python -m ftedge.calib.collect " + " ".join(collect[:-2]),
                  "python -m ftedge.quantize --model " + str(path) + " --trials 2"]
    return "; ".join(steps) if steps else "already present"


def run_vitb(args: argparse.Namespace, build: Path, item: Item, bar: tqdm,
             staging: Path) -> tuple[dict[str, Any], dict[str, list[float]]]:
    """The vitb section of the report, and each configuration's per-frame end-to-end times."""
    model = args.vitb_model
    out: dict[str, Any] = {"model": str(model)}
    try:
        manifest = check_model(model, [], what="vitb")
    except CompareError:
        out.update(status="missing", note=f"no vitb export at {model}: make it with `make quantize PRESET=vitb` "
                                          "(export with random weights, calibration, int8), or run compare with "
                                          "--vitb-export (a smaller calibration, a few minutes)")
        bar.update(len(VITB_SETTINGS) * len(PRECISIONS))
        return out, {}
    int8 = has_int8(model)
    configs = [Config(p, s) for s in VITB_SETTINGS for p in PRECISIONS if p == "fp32" or int8]
    source, frames = vitb_source(item, args.vitb_frames, args.cache / "vitb")
    runs = {}
    for config in configs:
        bar.set_postfix_str(f"vitb {config.name}")
        run = run_one(build, model, Item(item.name, source, item.init_box, frames, item.fps, item.seq, False),
                      config, "file", None, args.threads, frames=frames, source=source,
                      where=f"vitb ({model})/{config.name}/{item.name}")
        runs[config.name] = run
        folder = staging / "results" / "vitb" / config.name
        folder.mkdir(parents=True, exist_ok=True)
        with atomic_path(folder / f"{item.name}.jsonl") as tmp:
            tmp.write_text("".join(json.dumps(f) + "\n" for f in run.lines) + json.dumps({"summary": run.summary}) + "\n")
        bar.update(1)
    stats = {name: config_stats([r]) for name, r in runs.items()}
    out.update(status="measured" if int8 else "measured (fp32 only)", preset=manifest["model"]["preset"],
               trained=manifest["model"].get("trained"), sequence=item.name, frames=frames,
               source=str(source), sizes=graph_sizes(model, manifest), configs=stats, ratios=ratios(stats),
               labels={name: runs[name].config.label() for name in runs})
    if not int8:
        out["note"] = f"{model} has no int8 graphs: `make quantize PRESET=vitb` (or --vitb-export) adds them"
        bar.update(len(VITB_SETTINGS) * len(PRECISIONS) - len(configs))
    return out, {name: stage_values([r])["total"] for name, r in runs.items()}


# ---------------------------------------------------------------------------------------------
# Report

def mb(n: int | None) -> str:
    return "—" if n is None else f"{n / 1e6:.1f}"


def accuracy_tables(acc: dict[str, Any], labels: dict[str, str], baseline: str | None) -> list[str]:
    base = acc[baseline]["overall"] if baseline in acc else None
    head = "| configuration | AUC | P | Pnorm | SA |" + (" ΔAUC | ΔP | ΔPnorm | ΔSA |" if base else "")
    lines = [head, "|---|---|---|---|---|" + ("---|---|---|---|" if base else "")]
    for name, rep in acc.items():
        r = rep["overall"]
        row = f"| {labels[name]} | " + " | ".join(f"{r[k]:.1f}" for k in ("AUC", "P", "Pnorm", "SA")) + " |"
        if base:
            row += " " + " | ".join("—" if name == baseline else f"{r[k] - base[k]:+.1f}"
                                    for k in ("AUC", "P", "Pnorm", "SA")) + " |"
        lines.append(row)
    attrs = sorted({a for rep in acc.values() for a in rep["per_attribute"]})
    if attrs:
        counts = {a: next(rep["per_attribute"][a]["sequences"] for rep in acc.values() if a in rep["per_attribute"])
                  for a in attrs}
        lines += ["", "AUC per attribute (sequences):", "",
                  "| configuration | " + " | ".join(f"{a} ({counts[a]})" for a in attrs) + " |",
                  "|---|" + "---|" * len(attrs)]
        for name, rep in acc.items():
            lines.append(f"| {labels[name]} | " + " | ".join(
                f"{rep['per_attribute'][a]['AUC']:.1f}" if a in rep["per_attribute"] else "—" for a in attrs) + " |")
    return lines


def latency_tables(stats: dict[str, dict[str, Any]], labels: dict[str, str]) -> list[str]:
    lines = ["| configuration | frames | mean | p50 | p95 | p99 | max | fps | dropped | ATM duty |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for name, s in stats.items():
        t = s["latency_ms"]["total"]
        lines.append(f"| {labels[name]} | {t['count']} | {t['mean']:.1f} | {t['p50']:.1f} | {t['p95']:.1f} | "
                     f"{t['p99']:.1f} | {t['max']:.1f} | {s['fps']:.1f} | {s['dropped_frames']} "
                     f"({100 * s['drop_rate']:.1f} %) | {100 * s['atm_duty']:.0f} % |")
    stages = ("wait", "agc_crop", "sra", "atm", "post", "compute")
    lines += ["", "Per stage, ms: p50 / p95 / p99 (mean); ATM over the frames it ran on:", "",
              "| configuration | " + " | ".join(stages) + " |", "|---|" + "---|" * len(stages)]
    for name, s in stats.items():
        cells = []
        for stage in stages:
            st = s["latency_ms"][stage]
            cells.append("—" if not st["count"] else
                         f"{st['p50']:.2f} / {st['p95']:.2f} / {st['p99']:.2f} ({st['mean']:.2f})")
        lines.append(f"| {labels[name]} | " + " | ".join(cells) + " |")
    return lines


def ratio_table(rat: dict[str, dict[str, float]], acc: dict[str, Any] | None) -> list[str]:
    head = "| ATM setting | SRA mean | ATM mean | compute p50 | total p50 | total p95 | fps int8/fp32 |"
    lines = [head + (" ΔAUC | ΔSA |" if acc else ""), "|---|---|---|---|---|---|---|" + ("---|---|" if acc else "")]
    for setting, r in rat.items():
        cells = [f"{r[k]:.2f}x" if k in r else "—" for k in
                 ("sra_mean_speedup", "atm_mean_speedup", "compute_p50_speedup", "total_p50_speedup",
                  "total_p95_speedup")]
        row = f"| {setting} | " + " | ".join(cells) + f" | {r['fps_ratio']:.2f} |"
        if acc:
            a, b = acc.get(f"fp32-{setting}"), acc.get(f"int8-{setting}")
            row += (f" {b['overall']['AUC'] - a['overall']['AUC']:+.1f} | {b['overall']['SA'] - a['overall']['SA']:+.1f} |"
                    if a and b else " — | — |")
        lines.append(row)
    return lines


def markdown(report: dict[str, Any]) -> str:
    m, data, model = report["machine"], report["data"], report["model"]
    labels = report["labels"]
    modes = list(report["configs"])
    acc_mode = report.get("accuracy_mode")
    if data["kind"] == "synthetic":
        source = f"synthetic `{data['split']}` split v{data['split_version']}"
    elif data["kind"] == "dataset":
        source = f"`{data['path']}`"
    else:
        source = f"recording `{data['path']}` (no labels: latency only)"
    seqs = report["sequences"]
    frames = sum(s["frames"] for s in seqs)
    lines = [
        "# fp32 vs int8 through the C runtime", "",
        f"Model `{model['dir']}` ({model['preset']}, {'trained' if model['trained'] else 'random weights'}); "
        f"{source}: {len(seqs)} sequence(s), {frames} frames per configuration and mode "
        f"({', '.join(f'{s}' for s in sorted({s['frames'] for s in seqs}))} per sequence); "
        f"{len(report['config_names'])} configurations x {len(modes)} feeding mode(s), all in one run of "
        f"{report['wall_s'] / 60:.1f} minutes on the machine below (load average {', '.join(map(str, m['load_average'] or []))} "
        f"at the start, {', '.join(map(str, report.get('load_average_end') or []))} at the end; "
        "ratios are only comparable within this run).", "",
        f"Command: `{report['command']}`", "",
        "Feeding modes: " + "; ".join(f"**{k}**: {MODES[k]}" for k in modes) + ".", "",
    ]
    if acc_mode:
        base = report["accuracy_baseline"]
        lines += [f"## Headline ({acc_mode} mode)", "",
                  "Accuracy from the " + acc_mode + " mode (what a user gets live), "
                  + (f"deltas against {labels[base]}" if base else "no fp32 SRA+ATM run, so no deltas")
                  + "; end-to-end latency is capture to result.", ""]
        acc, st = report["accuracy"][acc_mode], report["configs"][acc_mode]
        lines += [("| configuration | AUC | P | Pnorm | SA | ΔAUC | ΔSA | e2e p50 ms | e2e p95 ms | fps | "
                   "dropped | ATM duty |"), "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        b = acc[base]["overall"] if base else None
        for name in report["config_names"]:
            r, s = acc[name]["overall"], st[name]
            d = (f"{r['AUC'] - b['AUC']:+.1f} | {r['SA'] - b['SA']:+.1f}" if b and name != base else "— | —")
            lines.append(f"| {labels[name]} | {r['AUC']:.1f} | {r['P']:.1f} | {r['Pnorm']:.1f} | {r['SA']:.1f} | {d} | "
                         f"{s['latency_ms']['total']['p50']:.1f} | {s['latency_ms']['total']['p95']:.1f} | "
                         f"{s['fps']:.1f} | {100 * s['drop_rate']:.1f} % | {100 * s['atm_duty']:.0f} % |")
        lines.append("")
    else:
        lines += ["No labels, so no accuracy: latency only.", ""]
    if any(report["ratios"].values()):
        lines += ["## int8 against fp32 (same run)", "",
                  "Speed-up = fp32 time / int8 time (above 1: int8 faster); ΔAUC/ΔSA: int8 minus fp32.", ""]
        for mode, rat in report["ratios"].items():
            if rat:
                lines += [f"**{mode}**:", ""] + ratio_table(rat, report["accuracy"].get(mode)) + [""]
    if report["accuracy"]:
        lines += ["## Accuracy", ""]
        for mode, acc in report["accuracy"].items():
            lines += [f"### {mode} mode" + (" (the headline)" if mode == acc_mode else
                                             " (no drops: for comparison only)"), ""]
            lines += accuracy_tables(acc, labels, report["accuracy_baseline"]) + [""]
            lines += [f"Success and precision plots: `accuracy/{mode}/success.png`, `accuracy/{mode}/precision.png`.", ""]
    lines += ["## Latency", "",
              "All tracked frames of all sequences pooled (percentiles of the pooled values, nearest rank; "
              "not averages of per-sequence percentiles). total = capture to result (in camera mode it "
              "includes the time a frame waited in the driver's queue); compute = the runtime's work on the frame; "
              "wait = time waiting for the next frame; fps = processed frames / (wait + compute); "
              "dropped = source frames the runtime never saw.", ""]
    for mode in modes:
        lines += [f"### {mode} mode", ""] + latency_tables(report["configs"][mode], labels) + [""]
    lines += ["Plots: `latency_cdf.png` (end-to-end CDF per configuration), `latency_stages.png` (mean per stage)"
              + (", `atm_duty.png`." if report["budgets"] else "."), ""]
    if report["budgets"]:
        lines += ["## ATM auto: budgets, duty cycle, misses", ""]
        for mode, b in report["budgets"].items():
            if b["chosen_from"] == "measured":
                lines += [f"**{mode}**: measured on `{b['sequence']}` ({b['frames']} frames), fp32: SRA-only p50 "
                          f"{b['fp32_sra_p50_ms']['total']:.1f} ms end to end ({b['fp32_sra_p50_ms']['compute']:.1f} compute), "
                          f"SRA+ATM p50 {b['fp32_sra_atm_p50_ms']['total']:.1f} ms ({b['fp32_sra_atm_p50_ms']['compute']:.1f}); "
                          f"the runtime's ATM estimate (mean + 4 deviations) {b['atm_estimate_ms']:.1f} ms. The runtime "
                          "runs ATM when the time from capture to the end of SRA plus that estimate (plus a "
                          f"{b['hysteresis_ms']:g} ms hysteresis if ATM was off on the frame before) fits the budget, so a "
                          "budget between the two medians would hardly ever run it. Each budget is a percentile of that "
                          "time to the decision + the estimate + half the hysteresis: "
                          + ", ".join(f"{lvl} = p{LEVEL_PERCENTILE[lvl]} {b['decision_time_percentiles_ms'][lvl]:.1f} + "
                                      f"{b['atm_estimate_ms']:.1f} + {b['hysteresis_ms'] / 2:g} = **{v:.1f} ms**"
                                      for lvl, v in b["budgets_ms"].items())
                          + ".", ""]
            else:
                lines += [f"**{mode}**: budgets given on the command line: "
                          + ", ".join(f"{lvl} {v:.1f} ms" for lvl, v in b["budgets_ms"].items()) + ".", ""]
        lines += ["| mode | configuration | budget ms | ATM duty | over budget | switches | total p50 | total p95 |",
                  "|---|---|---|---|---|---|---|---|"]
        for mode in modes:
            for name, s in report["configs"][mode].items():
                if s["budget_ms"] is None:
                    continue
                t = s["latency_ms"]["total"]
                lines.append(f"| {mode} | {labels[name]} | {s['budget_ms']:.1f} | {100 * s['atm_duty']:.0f} % | "
                             f"{s['over_budget']} ({100 * s['over_budget_rate']:.1f} %) | {s['atm_switches']} | "
                             f"{t['p50']:.1f} | {t['p95']:.1f} |")
        lines.append("")
    sizes, ids = model["sizes"], model.get("sha256", {})
    lines += ["## Size, memory, start-up", "",
              "| graph | fp32 MB | int8 MB | fp32 SHA-256 | int8 SHA-256 |", "|---|---|---|---|---|"]
    for role, v in sizes.items():
        sha = [(ids.get(role, {}).get(p) or "—")[:12] for p in ("fp32", "int8")]
        lines.append(f"| {role} | {mb(v.get('fp32'))} | {mb(v.get('int8'))} | {sha[0]} | {sha[1]} |")
    lines += ["", "| mode | configuration | peak RSS MB | start-up to first frame ms (mean / max) |", "|---|---|---|---|"]
    for mode in modes:
        for name, s in report["configs"][mode].items():
            su = s["startup_to_first_frame_ms"]
            lines.append(f"| {mode} | {labels[name]} | {s['peak_rss_kb'] / 1024:.0f} | {su['mean']:.0f} / {su['max']:.0f} |")
    lines += ["", "## ViT-B (paper architecture), latency only", ""]
    vitb = report["vitb"]
    if vitb.get("status", "").startswith("measured"):
        lines += [f"`{vitb['model']}` (preset {vitb['preset']}, "
                  f"{'trained' if vitb['trained'] else 'random weights: timing only'}), file mode, "
                  f"{vitb['frames']} frames from `{vitb['sequence']}`"
                  + (" (played forwards and backwards)" if data["kind"] != "y4m" else "") + ".", ""]
        lines += latency_tables(vitb["configs"], vitb["labels"]) + [""]
        if vitb["ratios"]:
            lines += ratio_table(vitb["ratios"], None) + [""]
        lines += ["| graph | fp32 MB | int8 MB |", "|---|---|---|"]
        for role, v in vitb["sizes"].items():
            lines.append(f"| {role} | {mb(v.get('fp32'))} | {mb(v.get('int8'))} |")
        lines += ["", "Plot: `vitb_latency_cdf.png`.", ""]
        if vitb.get("made"):
            lines += [f"Made by this run: {vitb['made']}.", ""]
    if vitb.get("note"):
        lines += [vitb["note"] + ".", ""]
    lines += ["## Machine", "", machine.markdown(m), ""]
    return "\n".join(lines)


def publish(staging: Path, out: Path) -> None:
    """Moves the new report into --out: folders swapped whole, files renamed over the old ones
    (report.md last), leftovers of an older report that this one does not make removed."""
    made = {p.name for p in staging.iterdir()}
    for name in REPORT_ENTRIES:
        src, dst = staging / name, out / name
        if name not in made:
            if dst.is_dir() and not dst.is_symlink():
                shutil.rmtree(dst)
            elif dst.exists() or dst.is_symlink():
                dst.unlink()
            continue
        if src.is_dir():
            old = out / f".{name}.old-{os.getpid()}"
            if dst.exists():
                os.replace(dst, old)
            os.replace(src, dst)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(src, dst)


def compare(args: argparse.Namespace, argv: list[str]) -> dict[str, Any]:
    started = time.perf_counter()
    configs = parse_configs(args.configs)
    modes = parse_modes(args.modes)
    manifest = check_model(args.model, configs)
    if args.vitb_model_given and not args.no_vitb and not args.vitb_export:
        check_model(args.vitb_model, [], what="--vitb-model")
    levels = sorted({c.level for c in configs if c.level}, key=list(LEVEL_PERCENTILE).index)
    if args.budgets:
        missing = [lvl for lvl in levels if lvl not in args.budgets]
        if missing:
            raise CompareError(f"--budgets gives {', '.join(args.budgets)} but the configurations need "
                               f"{', '.join(missing)}; give three budgets (lo,mid,hi) or choose other --configs")
    items, data = load_items(args)
    if not items:
        raise CompareError("no sequences to run (check --data / --limit)")
    build = runtime.build()
    args.out.mkdir(parents=True, exist_ok=True)
    description = machine.describe(threads=args.threads)
    staging = Path(tempfile.mkdtemp(prefix=".compare-staging-", dir=args.out))
    try:
        report = _compare(args, argv, configs, modes, manifest, items, data, build, levels, description, staging)
        report["wall_s"] = time.perf_counter() - started
        report["load_average_end"] = machine.load_average()
        write_json(staging / "report.json", report)
        with atomic_path(staging / "report.md") as tmp:
            tmp.write_text(markdown(report))
        publish(staging, args.out)
        return report
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def _compare(args: argparse.Namespace, argv: list[str], configs: list[Config], modes: list[str],
             manifest: dict[str, Any], items: list[Item], data: dict[str, Any], build: Path, levels: list[str],
             description: dict[str, Any], staging: Path) -> dict[str, Any]:
    vitb_runs = 0 if args.no_vitb else len(VITB_SETTINGS) * len(PRECISIONS)
    total = (len(modes) * len(items) * len(configs) + (2 * len(modes) if levels and not args.budgets else 0)
             + vitb_runs)
    budgets: dict[str, dict[str, Any]] = {}
    runs: dict[str, dict[str, list[Run]]] = {m: {c.name: [] for c in configs} for m in modes}
    with tqdm(total=total, desc="compare", unit="run", disable=None) as bar:
        for mode in modes:
            if levels:
                budgets[mode] = (measure_budgets(build, args.model, items[0], mode, args.threads, bar)
                                 if not args.budgets else {"budgets_ms": dict(args.budgets), "chosen_from": "--budgets"})
            for item in items:
                for config in configs:
                    bar.set_postfix_str(f"{mode} {config.name} {item.name}")
                    budget = budgets[mode]["budgets_ms"][config.level] if config.level else None
                    run = run_one(build, args.model, item, config, mode, budget, args.threads)
                    save_run(run, staging / "results" / mode / config.name)
                    runs[mode][config.name].append(run)
                    bar.update(1)
        vitb: dict[str, Any] = {"status": "skipped (--no-vitb)"}
        vitb_totals: dict[str, list[float]] = {}
        if not args.no_vitb:
            made = make_vitb_export(args.vitb_model, bar.write) if args.vitb_export else None
            vitb, vitb_totals = run_vitb(args, build, items[0], bar, staging)
            if made:
                vitb["made"] = made

    stats = {m: {name: config_stats(rs) for name, rs in per.items()} for m, per in runs.items()}
    labels = {c.name: c.label() for c in configs}
    ort = sorted({v for per in stats.values() for s in per.values() for v in s["onnxruntime"]})
    description["onnxruntime"] = ", ".join(ort)

    accuracy: dict[str, Any] = {}
    if items[0].labelled:
        label_rows = [(it.name, it.seq.exist, it.seq.gt_rect, it.seq.attributes) for it in items]
        for mode in modes:
            folders = [staging / "results" / mode / c.name for c in configs]
            accuracy[mode] = evaluate_run(folders, label_rows, staging / "accuracy" / mode,
                                          BASELINE if BASELINE in labels else None)
    acc_mode = ("camera" if "camera" in accuracy else "file") if accuracy else None

    # Plots
    cdf = {m: {c.label(budgets.get(m, {}).get("budgets_ms", {}).get(c.level) if c.level else None):
               stage_values(runs[m][c.name])["total"] for c in configs} for m in modes}
    periods = {m: (1000.0 / items[0].fps if m == "camera" else None) for m in modes}
    plots = [compare_plots.latency_cdf(cdf, staging / "latency_cdf.png", periods).name,
             compare_plots.stage_bars({m: {c.label(): stats[m][c.name]["mean_ms_per_tracked_frame"] for c in configs}
                                       for m in modes}, staging / "latency_stages.png").name]
    if levels:
        points: dict[str, list[tuple[float, float, float]]] = {}
        for m in modes:
            for c in configs:
                s = stats[m][c.name]
                if c.level:
                    points.setdefault(f"{m} {c.precision}", []).append(
                        (s["budget_ms"], s["atm_duty"], s["over_budget_rate"] or 0.0))
        plots.append(compare_plots.atm_duty(points, staging / "atm_duty.png").name)
    if vitb_totals:
        plots.append(compare_plots.latency_cdf(
            {"vitb, file mode": {vitb["labels"][n]: v for n, v in vitb_totals.items()}},
            staging / "vitb_latency_cdf.png", {}, title="vitb: end-to-end latency, file mode").name)

    return {
        "schema": SCHEMA,
        "command": " ".join(["python -m ftedge.compare", *(shlex.quote(a) for a in argv)]),
        "machine": description,
        "model": {"dir": str(args.model), "preset": manifest["model"]["preset"],
                  "trained": manifest["model"].get("trained"), "sizes": graph_sizes(args.model, manifest),
                  "sha256": graph_ids(manifest)},
        "data": data,
        "sequences": [{"name": it.name, "frames": it.frames, "fps": it.fps, "source": str(it.source),
                       "attributes": list(it.seq.attributes)} for it in items],
        "modes": {m: MODES[m] for m in modes},
        "config_names": [c.name for c in configs],
        "labels": labels,
        "budgets": budgets,
        "configs": stats,
        "ratios": {m: ratios(stats[m]) for m in modes},
        "accuracy_mode": acc_mode,
        "accuracy_baseline": BASELINE if BASELINE in labels else None,
        "accuracy": accuracy,
        "vitb": vitb,
        "plots": plots,
    }


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m ftedge.compare", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", type=Path, default=Path("artifacts/vitn"),
                        help="export folder with int8 variants (default artifacts/vitn; `make quantize`)")
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--split", choices=SPLITS, help="synthetic split (default test)")
    source.add_argument("--data", type=Path, help="AntiUAV410/Anti-UAV folder (or one sequence folder)")
    source.add_argument("--y4m", type=Path, help="a recorded camera .y4m (needs --init): latency only")
    parser.add_argument("--init", type=parse_box, help='the target on the first frame of --y4m: "x y w h"')
    parser.add_argument("--limit", type=int, help="only the first N sequences")
    parser.add_argument("--sequences", type=lambda v: [n for n in v.split(",") if n],
                        help="only these sequences, comma-separated names (instead of --limit)")
    parser.add_argument("--frames", type=int, help="only the first N frames of each sequence")
    parser.add_argument("--configs", default="all",
                        help="comma-separated: " + ", ".join(c.name for c in ALL_CONFIGS) + " (default all; "
                             "patterns such as 'int8-*' work)")
    parser.add_argument("--modes", default="camera,file", help="camera, file or camera,file (default both)")
    parser.add_argument("--budgets", type=parse_budgets,
                        help="ATM auto budgets in ms instead of measured ones: lo,mid,hi (or lo,hi or one)")
    parser.add_argument("--threads", type=int, default=2, help="ONNX Runtime intra-op threads (default 2)")
    parser.add_argument("--no-vitb", action="store_true", help="skip the vitb latency runs")
    parser.add_argument("--vitb-model", type=Path, help="vitb export to time (default artifacts/vitb)")
    parser.add_argument("--vitb-export", action="store_true",
                        help="make the vitb export (random weights) and its int8 graphs first if missing (minutes)")
    parser.add_argument("--vitb-frames", type=int, default=240, help="frames timed on vitb per configuration (default 240)")
    parser.add_argument("--cache", type=Path, default=Path("data/y4m"), help="Y4M copies of the sequences")
    parser.add_argument("--out", type=Path, default=Path("results/compare"))
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    if (args.y4m is None) != (args.init is None):
        parser.error("--y4m and --init go together: a recording needs the target's first-frame box")
    for name in ("limit", "frames", "vitb_frames", "threads"):
        value = getattr(args, name)
        if value is not None and value < (2 if name in ("frames", "vitb_frames") else 1):
            parser.error(f"--{name.replace('_', '-')} must be at least {2 if name in ('frames', 'vitb_frames') else 1}")
    args.vitb_model_given = args.vitb_model is not None
    args.vitb_model = args.vitb_model or Path("artifacts/vitb")
    try:
        report = compare(args, argv)
    except (CompareError, DatasetError, Y4mError, ResultsError, ManifestError, runtime.RuntimeRunError, OSError) as err:
        print(f"ftedge.compare: {str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__}",
              file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("ftedge.compare: interrupted; the previous report is unchanged", file=sys.stderr)
        return 130
    acc_mode = report["accuracy_mode"]
    for name in report["config_names"]:
        parts = [report["labels"][name]]
        if acc_mode:
            r = report["accuracy"][acc_mode][name]["overall"]
            parts.append(f"AUC {r['AUC']:.1f} SA {r['SA']:.1f} ({acc_mode})")
        for mode, per in report["configs"].items():
            t = per[name]["latency_ms"]["total"]
            parts.append(f"{mode} p50 {t['p50']:.1f} p95 {t['p95']:.1f} ms")
        print(", ".join(parts))
    print(f"report: {args.out / 'report.md'} ({report['wall_s'] / 60:.1f} min)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The vitb (paper architecture) latency runs in file mode, and the vitb export they use."""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path
from typing import Any

from tqdm import tqdm

from ftedge.atomic import atomic_path
from ftedge.compare.configs import CompareError, Config, Item, PRECISIONS, VITB_SETTINGS
from ftedge.compare.runs import check_model, graph_sizes, has_int8, run_one
from ftedge.compare.stats import config_stats, ratios, stage_values
from ftedge.y4m import read_y4m, write_y4m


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
    from ftedge.export.cli import main as export_main
    from ftedge.quantize.cli import main as quantize_main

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

"""The paper's ablation on the fixed synthetic test split, with the reference tracker.

  python -m ftedge.eval.ablation --model artifacts/vitn             # full test split, a few minutes
  python -m ftedge.eval.ablation --model artifacts/vitn --limit 4   # a quick look

Configurations: fixed search factor 4 and 6 (no SRA, ATM on), SRA + ATM, and SRA with ATM
switched off at run time (the SRA-only graph the C runtime falls back to under load). Then
the reference tracker's speed per back-end (onnx, torch) on the same frames. Writes
results/ablation/{<config>/, report.md, report.json, success.png, precision.png}.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from ftedge.atomic import write_json, atomic_path
from ftedge.datasets import DatasetError, synthetic_sequence
from ftedge.eval.evaluate import labels_for, run as evaluate_run
from ftedge.eval.track import run_tracking
from ftedge.manifest import ManifestError, load_manifest
from ftedge.model.presets import DEFAULT_PRESET
from ftedge.synth.splits import SPLIT_VERSION, SPLITS, split_specs
from ftedge.tracker import settings_cli

CONFIGS: dict[str, dict[str, Any]] = {
    "fixed_factor_4": {"atm": True, "fixed_factor": 4.0},
    "fixed_factor_6": {"atm": True, "fixed_factor": 6.0},
    "sra_atm": {"atm": True, "fixed_factor": None},
    "sra_atm_off": {"atm": False, "fixed_factor": None},
}


def measure_fps(model: Path, split: str, limit: int, backend: str, threads: int, out: Path) -> float:
    seqs = [synthetic_sequence(s) for s in split_specs(split, limit)]
    start = time.perf_counter()
    results = run_tracking(model, seqs, out / f"fps_{backend}", backend=backend, atm=True, threads=threads)
    frames = sum(len(r) for r in results.values())
    return frames / (time.perf_counter() - start)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m ftedge.eval.ablation", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", type=Path, default=Path("artifacts") / DEFAULT_PRESET,
                        help=f"export folder holding manifest.json (default artifacts/{DEFAULT_PRESET})")
    parser.add_argument("--split", choices=SPLITS, default="test")
    parser.add_argument("--limit", type=int, help="only the first N sequences")
    parser.add_argument("--configs", nargs="+", choices=list(CONFIGS), default=list(CONFIGS))
    parser.add_argument("--precision", choices=["fp32", "int8", "auto"], default="fp32",
                        help="graph variants the configurations run with (onnx back-end)")
    parser.add_argument("--fps-sequences", type=int, default=2, help="sequences timed per back-end (0: skip)")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("results/ablation"))
    settings_cli.add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        manifest = load_manifest(args.model)
        specs = split_specs(args.split, args.limit)
        labels = labels_for(None, args.split, args.limit)
        folders = []
        suffix = "" if args.precision == "fp32" else f"_{args.precision}"
        for name in args.configs:
            cfg = CONFIGS[name]
            seqs = [synthetic_sequence(s) for s in specs]
            run_tracking(args.model, seqs, args.out / f"{name}{suffix}", precision=args.precision, atm=cfg["atm"],
                         fixed_factor=cfg["fixed_factor"], threads=args.threads,
                         settings=settings_cli.overrides(args))
            folders.append(args.out / f"{name}{suffix}")
        report = evaluate_run(folders, labels, args.out, baseline=f"sra_atm{suffix}")
        fps = ({b: measure_fps(args.model, args.split, args.fps_sequences, b, args.threads, args.out)
                for b in ("onnx", "torch")} if args.fps_sequences else {})
    except (DatasetError, ManifestError, ValueError) as err:
        print(f"ftedge.eval.ablation: {err}", file=sys.stderr)
        return 2
    meta = {"model": str(args.model), "preset": manifest["model"]["preset"], "trained": manifest["model"]["trained"],
            "split": args.split, "split_version": SPLIT_VERSION, "sequences": len(specs),
            "frames": sum(s.length for s in specs), "precision": args.precision,
            "fps_reference_tracker": fps, "threads": args.threads,
            "date": time.strftime("%Y-%m-%d")}
    write_json(args.out / "report.json", {"meta": meta, "configurations": report})
    text = (args.out / "report.md").read_text()
    if fps:
        text += (f"\nReference tracker speed (SRA + ATM, fp32, {args.threads} threads, {args.fps_sequences} "
                 "sequences): " + ", ".join(f"{b} {v:.1f} fps" for b, v in fps.items()) + "\n")
    with atomic_path(args.out / "report.md") as tmp:
        tmp.write_text(text)
    print(f"{meta['preset']} on {args.split} v{SPLIT_VERSION}: {meta['sequences']} sequences, {meta['frames']} frames\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())

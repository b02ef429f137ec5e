"""fp32 vs int8 ONNX Runtime latency of the SRA and ATM graphs of quantized exports.

  .venv/bin/python benchmarks/bench_quant.py artifacts/vitn artifacts/vitb [--threads 2]

Each folder must hold an export with int8 variants (`make quantize`). Graphs are timed in
alternating blocks of runs so the machine's drift hits fp32 and int8 alike; prints a markdown
table and writes results/bench_quant.json.
"""

from __future__ import annotations

import argparse
import datetime as dt
import platform
from pathlib import Path

import numpy as np
import onnxruntime as ort

from ftedge.atomic import write_json
from ftedge.manifest import load_manifest
from ftedge.quantize import timed_pair


def random_feeds(path: Path) -> dict[str, np.ndarray]:
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    rng = np.random.default_rng(0)
    return {i.name: (rng.uniform(0, 255, i.shape) if i.name in ("template", "search") else
                     rng.normal(0, 1, i.shape)).astype(np.float32) for i in sess.get_inputs()}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("exports", type=Path, nargs="+")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--rounds", type=int, default=8, help="alternating blocks of 10 runs per precision")
    parser.add_argument("--json", type=Path, default=Path("results/bench_quant.json"))
    args = parser.parse_args()
    rows = []
    for folder in args.exports:
        manifest = load_manifest(folder)
        for role in ("sra", "atm"):
            variants = manifest["graphs"][role]["variants"]
            if "int8" not in variants:
                raise SystemExit(f"{folder}: no int8 {role} graph; run `make quantize MODEL_DIR={folder}` first")
            fp32, int8 = folder / variants["fp32"]["file"], folder / variants["int8"]["file"]
            ms32, ms8 = timed_pair(fp32, int8, random_feeds(fp32), args.threads, args.rounds)
            rows.append({"preset": manifest["model"]["preset"], "graph": role, "ms_fp32": ms32, "ms_int8": ms8,
                         "speedup": ms32 / ms8, "mb_fp32": fp32.stat().st_size / 1e6, "mb_int8": int8.stat().st_size / 1e6})
    print("| preset | graph | fp32 ms | int8 ms | speed-up | fp32 MB | int8 MB |\n|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['preset']} | {r['graph']} | {r['ms_fp32']:.2f} | {r['ms_int8']:.2f} | {r['speedup']:.2f}x "
              f"| {r['mb_fp32']:.1f} | {r['mb_int8']:.1f} |")
    cpu = next((line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                if line.startswith("model name")), platform.processor())
    print(f"\n{cpu}, onnxruntime {ort.__version__}, {args.threads} threads, {dt.date.today()}")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    write_json(args.json, {"cpu": cpu, "onnxruntime": ort.__version__, "threads": args.threads, "rows": rows,
                           "date": dt.date.today().isoformat()})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

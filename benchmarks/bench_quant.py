"""fp32 vs int8 ONNX Runtime latency of the SRA and ATM graphs of quantized exports.

  .venv/bin/python benchmarks/bench_quant.py artifacts/vitn artifacts/vitb [--threads 2]

Each folder must hold an export with int8 variants (`make quantize`). Graphs are timed in
alternating blocks of runs so the machine's drift hits fp32 and int8 alike (both sessions are
made once, as the runtime does); prints a markdown table and writes results/bench_quant.json.
Besides the ratio of the medians it reports the median of the per-round ratios (each round's
fp32 and int8 blocks run back to back, so the pair sees the same load) and the ratio of the
fastest blocks (closest to an idle machine), since other jobs share this machine.
"""

from __future__ import annotations

import argparse
import datetime as dt
import platform
import statistics
import time
from pathlib import Path

import numpy as np
import onnxruntime as ort

from ftedge.atomic import write_json
from ftedge.manifest import load_manifest
from ftedge.ort_session import session


def random_feeds(path: Path) -> dict[str, np.ndarray]:
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    rng = np.random.default_rng(0)
    return {i.name: (rng.uniform(0, 255, i.shape) if i.name in ("template", "search") else
                     rng.normal(0, 1, i.shape)).astype(np.float32) for i in sess.get_inputs()}


def interleaved(fp32: Path, int8: Path, feeds: dict[str, np.ndarray], threads: int, rounds: int,
                runs: int = 10) -> tuple[list[float], list[float]]:
    """Per round, the median latency (ms) of a block of runs of each precision, back to back."""
    b32, b8 = interleaved_blocks([session(fp32, threads), session(int8, threads)], feeds, rounds, runs)
    return b32, b8


def interleaved_blocks(sessions: list[ort.InferenceSession], feeds: dict[str, np.ndarray], rounds: int,
                       runs: int = 10) -> list[list[float]]:
    """Per session, per round, the median latency (ms) of a block of `runs` runs; the sessions
    take turns within each round so the machine's drift hits them alike."""
    for s in sessions:
        for _ in range(5):
            s.run(None, feeds)
    blocks: list[list[float]] = [[] for _ in sessions]
    for _ in range(rounds):
        for s, out in zip(sessions, blocks):
            times = []
            for _ in range(runs):
                start = time.perf_counter()
                s.run(None, feeds)
                times.append((time.perf_counter() - start) * 1000)
            out.append(statistics.median(times))
    return blocks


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
            b32, b8 = interleaved(fp32, int8, random_feeds(fp32), args.threads, args.rounds)
            ms32, ms8 = statistics.median(b32), statistics.median(b8)
            rows.append({"preset": manifest["model"]["preset"], "graph": role, "ms_fp32": ms32, "ms_int8": ms8,
                         "speedup": ms32 / ms8,
                         "speedup_paired": statistics.median(a / b for a, b in zip(b32, b8)),
                         "speedup_fastest_blocks": min(b32) / min(b8), "blocks_fp32": b32, "blocks_int8": b8,
                         "int8_settings": variants["int8"].get("quantization", {}).get("settings"),
                         "mb_fp32": fp32.stat().st_size / 1e6, "mb_int8": int8.stat().st_size / 1e6})
    print("| preset | graph | fp32 ms | int8 ms | speed-up | paired | fastest blocks | fp32 MB | int8 MB |\n"
          "|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['preset']} | {r['graph']} | {r['ms_fp32']:.2f} | {r['ms_int8']:.2f} | {r['speedup']:.2f}x "
              f"| {r['speedup_paired']:.2f}x | {r['speedup_fastest_blocks']:.2f}x | {r['mb_fp32']:.1f} | {r['mb_int8']:.1f} |")
    cpu = next((line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                if line.startswith("model name")), platform.processor())
    print(f"\n{cpu}, onnxruntime {ort.__version__}, {args.threads} threads, {dt.date.today()}")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    write_json(args.json, {"cpu": cpu, "onnxruntime": ort.__version__, "threads": args.threads, "rows": rows,
                           "date": dt.date.today().isoformat()})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

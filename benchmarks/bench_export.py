"""Per-preset size and ONNX Runtime fp32 latency of the exported graphs on this machine.

  .venv/bin/python benchmarks/bench_export.py [--presets vitt micro] [--threads 2] [--runs 30]

Prints a markdown table (parameters, MACs, median latency per graph) and writes every number
to results/bench_export.json. For the edge presets it also times the SRA graph with the
3-channel input, which is what the thermal-native default is chosen by.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import platform
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
import onnxruntime as ort
import torch
from torch.utils.flop_counter import FlopCounterMode
from tqdm import tqdm

from ftedge.atomic import write_json
from ftedge.export.cli import export_graphs
from ftedge.model.focustrack import FocusTrack, build_model
from ftedge.model.graphs import IMAGENET_RGB, THERMAL_NATIVE, AtmGraph, InputLayout, SraGraph, with_input_layout
from ftedge.model.presets import PRESETS, THERMAL_NATIVE_DEFAULT, get_preset


def count_params(module: torch.nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


def count_macs(module: torch.nn.Module, args: tuple[torch.Tensor, ...]) -> int:
    # FlopCounterMode's module tracker wants autograd on; frozen weights keep it cheap.
    for p in module.parameters():
        p.requires_grad_(False)
    with FlopCounterMode(display=False) as counter:
        module(*args)
    return counter.get_total_flops() // 2


def median_latencies_ms(paths: list[Path], threads: int, runs: int, warmup: int = 5) -> list[float]:
    """Median latency of each graph, timed round-robin so machine noise hits all alike."""
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    rng = np.random.default_rng(0)
    sessions, feeds = [], []
    for path in paths:
        sess = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
        sessions.append(sess)
        feeds.append({i.name: (rng.uniform(0, 255, i.shape) if i.name in ("template", "search") else
                               rng.normal(0, 1, i.shape)).astype(np.float32) for i in sess.get_inputs()})
    times: list[list[float]] = [[] for _ in paths]
    for i in range(warmup + runs):
        for sess, feed, bucket in zip(sessions, feeds, times):
            start = time.perf_counter()
            sess.run(None, feed)
            if i >= warmup:
                bucket.append((time.perf_counter() - start) * 1000)
    return [statistics.median(t) for t in times]


def sra_inputs(model: FocusTrack, layout: InputLayout) -> tuple[torch.Tensor, torch.Tensor]:
    cfg = model.cfg
    return (torch.rand(1, layout.channels, cfg.template_size, cfg.template_size) * 255,
            torch.rand(1, layout.channels, cfg.search_size, cfg.search_size) * 255)


def bench_preset(name: str, threads: int, runs: int, work: Path) -> dict[str, object]:
    model = build_model(get_preset(name), seed=0)
    layout = THERMAL_NATIVE if THERMAL_NATIVE_DEFAULT[name] else IMAGENET_RGB
    graph_model = with_input_layout(model, layout)
    z, x = sra_inputs(graph_model, layout)
    with torch.no_grad():
        feats = tuple(graph_model.forward_sra(z, x).atm_features)
    sra_params = count_params(model) - count_params(model.decoder)
    row: dict[str, object] = {
        "preset": name, "input_channels": layout.channels,
        "params_sra_m": sra_params / 1e6, "params_atm_m": count_params(model.decoder) / 1e6,
        "gmacs_sra": count_macs(SraGraph(graph_model), (z, x)) / 1e9,
        "gmacs_atm": count_macs(AtmGraph(graph_model, False), feats) / 1e9,
    }
    out = work / name
    out.mkdir()
    graphs = export_graphs(model, layout, out, full_mask=False, opset=18, roles=("sra", "atm"))
    files = [out / graphs[role]["variants"]["fp32"]["file"] for role in ("sra", "atm")]
    if layout.thermal_native:  # the alternative the default was chosen against
        rgb_dir = out / "rgb"
        rgb_dir.mkdir()
        rgb = export_graphs(model, IMAGENET_RGB, rgb_dir, full_mask=False, opset=18, roles=("sra",))
        files.append(rgb_dir / rgb["sra"]["variants"]["fp32"]["file"])
    latencies = median_latencies_ms(files, threads, runs)
    for role, file, ms in zip(("sra", "atm"), files, latencies):
        row[f"ms_{role}"] = ms
        row[f"mb_{role}"] = file.stat().st_size / 1e6
    if layout.thermal_native:
        row["ms_sra_rgb_input"] = latencies[2]
    return row


def machine() -> dict[str, object]:
    cpu = next((line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                if line.startswith("model name")), platform.processor())
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    return {"cpu": cpu, "cores": len(os.sched_getaffinity(0)), "onnxruntime": ort.__version__,
            "torch": torch.__version__, "date": dt.date.today().isoformat(), "commit": commit}


def table(rows: list[dict[str, object]], threads: int) -> str:
    head = (f"| preset | input | params SRA / ATM (M) | GMACs SRA / ATM | SRA ms | ATM ms | SRA ms, 3-ch input |\n"
            f"|---|---|---|---|---|---|---|")
    lines = [head]
    for r in rows:
        rgb = f"{r['ms_sra_rgb_input']:.1f}" if "ms_sra_rgb_input" in r else "—"
        lines.append(f"| {r['preset']} | {r['input_channels']}-ch | {r['params_sra_m']:.2f} / {r['params_atm_m']:.2f} "
                     f"| {r['gmacs_sra']:.2f} / {r['gmacs_atm']:.3f} | {r['ms_sra']:.1f} | {r['ms_atm']:.2f} | {rgb} |")
    return "\n".join(lines) + f"\n\nONNX Runtime CPU, fp32, {threads} intra-op threads, median of the runs."


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--presets", nargs="+", choices=sorted(PRESETS), default=["vitb", "vits", "vitt", "micro"])
    parser.add_argument("--threads", type=int, default=2, help="ONNX Runtime intra-op threads (default 2)")
    parser.add_argument("--runs", type=int, default=50, help="timed runs per graph (after 5 warm-up runs)")
    parser.add_argument("--json", type=Path, default=Path("results/bench_export.json"))
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory(prefix="ftedge-bench-") as tmp:
        for name in tqdm(args.presets, desc="benchmark", unit="preset", disable=None):
            rows.append(bench_preset(name, args.threads, args.runs, Path(tmp)))
    info = machine()
    print(table(rows, args.threads))
    print(f"\n{info['cpu']}, {info['cores']} cores, onnxruntime {info['onnxruntime']}, {info['date']}, commit {info['commit']}")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    write_json(args.json, {"machine": info, "threads": args.threads, "runs": args.runs, "presets": rows})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Training speed per preset and phase: pairs/s of the optimizer step (forward, backward,
AdamW) on a fixed batch, and pairs/s of the synthetic pair sampler, on this machine.

  .venv/bin/python benchmarks/train_speed.py --presets vitn micro --phases joint 1 2 --batch 16

A benchmark, not a test: it reports what it measured and the machine's load average.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import torch

from ftedge.model.focustrack import build_model
from ftedge.model.presets import PRESETS, get_preset
from ftedge.synth.splits import split_specs
from ftedge.train.data import PairDataset, synthetic_source
from ftedge.train.objective import compute_losses, to_batch
from ftedge.train.phases import PHASES, param_groups, part_lrs, set_modes


def step_rate(preset: str, phase: str, batch: dict, steps: int, device: str) -> float:
    model = build_model(get_preset(preset), seed=0).to(device)
    lrs = part_lrs(PHASES[phase], 4e-4, 4e-5, 0.0)
    opt = torch.optim.AdamW(param_groups(model, lrs))
    set_modes(model, lrs)
    tensors = to_batch(batch, 0.5, device)
    times = []
    for i in range(steps + 1):  # the first step warms up
        t0 = time.perf_counter()
        loss = compute_losses(model, tensors, PHASES[phase], lrs)[0]["loss"]
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if device == "cuda":
            torch.cuda.synchronize()
        if i:
            times.append(time.perf_counter() - t0)
    return len(batch["present"]) / (sum(times) / len(times))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--presets", nargs="+", default=["vitn"], choices=sorted(PRESETS))
    p.add_argument("--phases", nargs="+", default=["joint", "1", "2"], choices=sorted(PHASES))
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--steps", type=int, default=3)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--device", default="cpu")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    data = PairDataset([synthetic_source(split_specs("train"), 1.0)], seed=0, negative_fraction=0.3)
    t0 = time.perf_counter()
    pairs = [data[i] for i in range(args.batch)]  # the window fills: most pairs render a new sequence
    cold = time.perf_counter() - t0
    t0 = time.perf_counter()
    pairs = [data[i] for i in range(args.batch, 2 * args.batch)]
    warm = time.perf_counter() - t0
    batch = torch.utils.data.default_collate(pairs)
    result = {"date": time.strftime("%Y-%m-%d %H:%M"), "machine": platform.processor() or platform.machine(),
              "cpus": os.cpu_count(), "threads": args.threads, "load_avg_1m_before": os.getloadavg()[0],
              "batch": args.batch, "device": args.device,
              "data_pairs_per_s": {"first_batch": args.batch / cold, "second_batch": args.batch / warm},
              "step_pairs_per_s": {}}
    for preset in args.presets:
        for phase in args.phases:
            rate = step_rate(preset, phase, batch, args.steps, args.device)
            result["step_pairs_per_s"][f"{preset}/phase-{phase}"] = round(rate, 2)
            print(f"{preset} phase {phase}: {rate:.2f} pairs/s (optimizer step, batch {args.batch})", flush=True)
    result["load_avg_1m_after"] = os.getloadavg()[0]
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()

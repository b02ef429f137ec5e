"""The comparison report: markdown tables from report.json's numbers, and publishing the staging
folder."""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Any


from ftedge import machine
from ftedge.compare.configs import FRAME_BUDGET_SHARE, LEVEL_PERCENTILE, MODES, REPORT_ENTRIES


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
                                      for lvl, v in b["budgets_ms"].items() if lvl in LEVEL_PERCENTILE)
                          + f"; frame = {FRAME_BUDGET_SHARE:.0%} of the frame period = "
                            f"**{b['budgets_ms']['frame']:.1f} ms** (re-detection's budget).", ""]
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

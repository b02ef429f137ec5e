"""What machine a measurement ran on: CPU model and the instruction sets that decide int8 speed,
cores, load, library versions, date and the git commit of the code.

  python -m ftedge.machine          # prints the description as JSON
"""

from __future__ import annotations

import datetime as dt
import json
import os
import platform
import subprocess
import sys
from pathlib import Path
from typing import Any

from ftedge import REPO

# The flags that matter for ONNX Runtime's fp32 and int8 kernels on x86.
CPU_FLAGS = ("avx2", "avx512f", "avx512_vnni", "avx_vnni", "amx_int8")


def cpuinfo(path: Path = Path("/proc/cpuinfo")) -> dict[str, Any]:
    """Model name, the interesting flags (present or not), logical and physical core counts."""
    try:
        text = path.read_text()
    except OSError:
        return {"model": platform.processor() or "unknown", "flags": {f: None for f in CPU_FLAGS},
                "logical_cpus": os.cpu_count(), "physical_cores": None}
    blocks = [b for b in text.split("\n\n") if b.strip()]
    fields = [dict((k.strip(), v.strip()) for k, _, v in (line.partition(":") for line in b.splitlines()) if k.strip())
              for b in blocks]
    first = fields[0] if fields else {}
    flags = set(first.get("flags", first.get("Features", "")).split())
    cores = {(f.get("physical id", "0"), f.get("core id", str(i))) for i, f in enumerate(fields) if "processor" in f}
    return {"model": first.get("model name", first.get("Hardware", platform.processor() or "unknown")),
            "flags": {f: f in flags for f in CPU_FLAGS},
            "logical_cpus": sum(1 for f in fields if "processor" in f) or os.cpu_count(),
            "physical_cores": len(cores) or None}


def git_commit(repo: Path = REPO) -> dict[str, Any]:
    """HEAD's commit ("unknown" outside a git checkout) and whether tracked files differ from it."""
    try:
        head = subprocess.run(["git", "-C", str(repo), "rev-parse", "HEAD"], capture_output=True, text=True,
                              timeout=10)
        if head.returncode != 0:
            return {"commit": "unknown", "dirty": None}
        status = subprocess.run(["git", "-C", str(repo), "status", "--porcelain", "--untracked-files=no"],
                                capture_output=True, text=True, timeout=10)
        return {"commit": head.stdout.strip(), "dirty": bool(status.stdout.strip()) if status.returncode == 0 else None}
    except (OSError, subprocess.TimeoutExpired):
        return {"commit": "unknown", "dirty": None}


def load_average() -> list[float] | None:
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except OSError:
        return None


def describe(threads: int | None = None, onnxruntime: str | None = None) -> dict[str, Any]:
    """The machine, for a report. threads: ONNX Runtime intra-op threads used; onnxruntime: the
    version the measured program reported (the C runtime's, not necessarily the Python wheel's)."""
    try:
        usable = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        usable = os.cpu_count()
    return {
        "cpu": cpuinfo(),
        "usable_cpus": usable,
        "threads": threads,
        "onnxruntime": onnxruntime,
        "kernel": f"{platform.system()} {platform.release()}",
        "arch": platform.machine(),
        "python": platform.python_version(),
        "date": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
        "load_average": load_average(),
        **git_commit(),
    }


def markdown(m: dict[str, Any]) -> str:
    cpu = m["cpu"]
    flags = ", ".join(f"{k} {'yes' if v else 'no' if v is not None else '?'}" for k, v in cpu["flags"].items())
    commit = m["commit"] + (" (with uncommitted changes)" if m.get("dirty") else "")
    rows = [("CPU", cpu["model"]), ("instruction sets", flags),
            ("cores", f"{cpu['physical_cores']} physical, {cpu['logical_cpus']} logical, {m['usable_cpus']} usable"),
            ("threads used", str(m["threads"])), ("ONNX Runtime", str(m["onnxruntime"])),
            ("system", f"{m['kernel']} {m['arch']}, Python {m['python']}"),
            ("load average at start", ", ".join(map(str, m["load_average"] or [])) or "?"),
            ("date", m["date"]), ("git commit", commit)]
    return "| | |\n|---|---|\n" + "".join(f"| {k} | {v} |\n" for k, v in rows)


if __name__ == "__main__":
    json.dump(describe(), sys.stdout, indent=2)
    print()

"""The manifest's rules in one place (ftedge.manifest): read without torch, and `auto` precision
resolved as the C runtime resolves it."""

from __future__ import annotations

import subprocess
import sys

import pytest

from ftedge.manifest import resolve_precision

BOTH = {"fp32": {"file": "sra.fp32.onnx"}, "int8": {"file": "sra.int8.onnx"}}
FP32 = {"fp32": {"file": "sra.fp32.onnx"}}


@pytest.mark.parametrize(("graph", "asked", "runs"), [
    ({"variants": BOTH, "recommended_precision": "int8"}, "auto", "int8"),
    ({"variants": BOTH, "recommended_precision": "fp32"}, "auto", "fp32"),
    ({"variants": BOTH, "recommended_precision": None}, "auto", "fp32"),   # null: no recommendation
    ({"variants": BOTH}, "auto", "fp32"),
    ({"variants": FP32, "recommended_precision": "int8"}, "auto", "fp32"),  # int8 graph missing
    ({"variants": FP32, "recommended_precision": "int8"}, "int8", "int8"),  # asked: the caller checks it exists
    ({"variants": BOTH, "recommended_precision": "int8"}, "fp32", "fp32"),
])
def test_auto_follows_the_recommendation_only_where_the_variant_exists(graph: dict, asked: str, runs: str) -> None:
    assert resolve_precision(graph, asked) == runs


def test_reading_a_manifest_imports_no_torch_onnx_or_onnxruntime() -> None:
    code = ("import sys, ftedge.manifest; heavy = {'torch', 'onnx', 'onnxruntime'} & set(sys.modules); "
            "print(sorted(heavy)); sys.exit(1 if heavy else 0)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr

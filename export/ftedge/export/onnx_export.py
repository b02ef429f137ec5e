"""Tracing a module to a static-shape ONNX file with torch.onnx (the dynamo exporter)."""

from __future__ import annotations

import contextlib
import io
import logging
import warnings
from pathlib import Path
from typing import Any

import onnx
import torch

OPSET = 18
EXPORTER = "torch.onnx.export(dynamo=True)"

_ONNX_DTYPES = {onnx.TensorProto.FLOAT: "float32", onnx.TensorProto.INT64: "int64",
                onnx.TensorProto.UINT8: "uint8", onnx.TensorProto.INT8: "int8"}


class ExportError(Exception):
    pass


def export_onnx(
    module: torch.nn.Module, args: tuple[torch.Tensor, ...], path: Path,
    input_names: list[str], output_names: list[str], opset: int = OPSET,
) -> None:
    """Export `module(*args)` to `path` (one self-contained file) and check the result."""
    module.eval()
    captured = io.StringIO()
    try:
        # The exporter narrates every pass on stdout; keep it for error messages only.
        with torch.no_grad(), warnings.catch_warnings(), contextlib.redirect_stdout(captured):
            warnings.simplefilter("ignore")
            logging.getLogger("torch.onnx").setLevel(logging.ERROR)
            torch.onnx.export(
                module, args, str(path), input_names=input_names, output_names=output_names,
                opset_version=opset, dynamo=True, external_data=False, optimize=True,
            )
        onnx.checker.check_model(str(path))
    except Exception as err:  # the exporter raises many types; report them uniformly
        detail = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise ExportError(f"exporting {path.name} failed: {detail}") from err
    actual = [o.name for o in onnx.load(str(path), load_external_data=False).graph.output]
    if actual != output_names:
        raise ExportError(f"exporting {path.name}: outputs {actual} != expected {output_names}")


def io_spec(path: Path) -> dict[str, list[dict[str, Any]]]:
    """Names, shapes and dtypes of a graph's inputs and outputs, as the manifest records them."""
    graph = onnx.load(str(path), load_external_data=False).graph

    def describe(values: Any) -> list[dict[str, Any]]:
        out = []
        for v in values:
            t = v.type.tensor_type
            out.append({"name": v.name, "shape": [d.dim_value for d in t.shape.dim],
                        "dtype": _ONNX_DTYPES.get(t.elem_type, str(t.elem_type))})
        return out

    return {"inputs": describe(graph.input), "outputs": describe(graph.output)}

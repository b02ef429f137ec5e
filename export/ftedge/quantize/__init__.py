"""Quantization: fp32 graphs to int8 with onnxruntime.quantization (`python -m ftedge.quantize`)."""

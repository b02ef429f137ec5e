"""Comparison: fp32 against int8 through the C runtime, for latency and accuracy in one run on
one machine (`python -m ftedge.compare`)."""

"""The one box syntax of every command, as the C runtime's (--init, [tracker] init_box and the
control channel's init): "x y w h" or "x,y,w,h" (spaces allowed around the commas)."""

from __future__ import annotations

import argparse
import math
import re

_NUMBER = r"\s*([^\s,]+)\s*"
_COMMAS = re.compile(",".join([_NUMBER] * 4))
_SPACES = re.compile(r"\s*" + r"\s+".join([r"([^\s,]+)"] * 4) + r"\s*")


def parse_box(text: str) -> list[float]:
    """argparse type: four finite numbers with w, h > 0."""
    match = (_COMMAS if "," in text else _SPACES).fullmatch(text)
    try:
        box = [float(v) for v in match.groups()] if match else []
    except ValueError:
        box = []
    if len(box) != 4 or not all(math.isfinite(v) for v in box) or box[2] <= 0 or box[3] <= 0:
        raise argparse.ArgumentTypeError(f"{text!r}: give the box as \"x y w h\" or x,y,w,h "
                                         "(finite numbers, w and h > 0)")
    return box

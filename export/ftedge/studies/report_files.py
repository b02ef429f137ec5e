"""A study's report as its two files, <stem>.md and <stem>.json, each written atomically."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ftedge.atomic import atomic_path, write_json


def write_report(out: Path, stem: str, text: str, data: dict[str, Any]) -> None:
    """`text` to out/<stem>.md and `data` to out/<stem>.json (out is made if missing)."""
    out.mkdir(parents=True, exist_ok=True)
    with atomic_path(out / f"{stem}.md") as tmp:
        tmp.write_text(text)
    write_json(out / f"{stem}.json", data)

"""Merge a board profile and a camera profile into the one INI file the runtime reads.

  python scripts/merge_ini.py firmware_cfg/boards/rpi5.ini firmware_cfg/cameras/boson-640.ini \
      [--set model.sra_precision=int8 ...] [-o ftedge.ini]

Every key the camera profile sets replaces the board's (its [source] keys, and the frame-rate-
dependent [tracker] reinit_after_absent and [atm] latency_budget_ms); --set replaces single
keys last. Both files are read with configparser (strict: a key twice, or a line that is not a
section, key or comment, is an error), and the result is checked against the plain dictionary
merge. The text is merged line by line so every comment stays: the board's file with each
replaced key's comment and value taken from the camera's file, camera keys the board lacks
appended to their section, and a header naming both sources.
"""

from __future__ import annotations

import argparse
import configparser
import re
import sys
from pathlib import Path

SECTION = re.compile(r"^\s*\[([^\]]+)\]\s*$")
KEY = re.compile(r"^\s*([^=;#\s\[][^=]*?)\s*=\s*(.*?)\s*$")


class MergeError(ValueError):
    pass


def read_ini(text: str, name: str) -> dict[str, dict[str, str]]:
    parser = configparser.ConfigParser(interpolation=None, strict=True, comment_prefixes=(";", "#"),
                                       inline_comment_prefixes=None, empty_lines_in_values=False,
                                       default_section="\0none")
    parser.optionxform = str  # keys as written
    try:
        parser.read_string(text, source=name)
    except configparser.Error as err:
        raise MergeError(f"{name}: {err}") from err
    return {s: dict(parser.items(s)) for s in parser.sections()}


def _blocks(text: str) -> tuple[list[str], list[tuple[str | None, list[str], str | None, str | None]]]:
    """The leading comment lines, then (section, comment lines, key, value) per key line; a
    section header is (section, [], None, None)."""
    lines = text.splitlines()
    head: list[str] = []
    i = 0
    while i < len(lines) and not SECTION.match(lines[i]) and not KEY.match(lines[i]):
        head.append(lines[i])
        i += 1
    while head and not head[-1].strip():
        head.pop()
    out: list[tuple[str | None, list[str], str | None, str | None]] = []
    section: str | None = None
    pending: list[str] = []
    for line in lines[i:]:
        m = SECTION.match(line)
        if m:
            section = m.group(1).strip()
            out.append((section, [], None, None))
            pending = []
            continue
        m = KEY.match(line)
        if m:
            out.append((section, pending, m.group(1), m.group(2)))
            pending = []
        elif line.strip():
            pending.append(line)
        else:
            pending = []
    return head, out


def merge_text(board: str, camera: str, *, board_name: str = "board.ini", camera_name: str = "camera.ini",
               overrides: dict[tuple[str, str], tuple[str, str]] | None = None) -> str:
    """overrides: (section, key) -> (value, why) applied after the camera."""
    board_d, camera_d = read_ini(board, board_name), read_ini(camera, camera_name)
    overrides = overrides or {}
    expected = {s: dict(kv) for s, kv in board_d.items()}
    for s, kv in camera_d.items():
        expected.setdefault(s, {}).update(kv)
    for (s, k), (v, _) in overrides.items():
        expected.setdefault(s, {})[k] = v

    b_head, b_blocks = _blocks(board)
    c_head, c_blocks = _blocks(camera)
    cam = {(s, k): (comments, v) for s, comments, k, v in c_blocks if k is not None}
    out = [f"; /etc/ftedge/ftedge.ini, made by `make bundle` from {board_name} (board) with",
           f"; {camera_name} (camera) merged over it: the camera's keys replace the board's.",
           "; Edit here, then: sudo systemctl restart ftedge", ";", *b_head, ";",
           f"; ---- camera profile {camera_name} ----", *c_head]

    def emit(section: str, key: str, comments: list[str], value: str) -> None:
        if (section, key) in overrides:
            value, why = overrides[(section, key)]
            comments = [*comments, f"; set by make bundle: {why}"]
        elif (section, key) in cam:
            comments, value = cam[(section, key)]
            comments = comments or [f"; from {camera_name}"]
        out.extend(comments)
        out.append(f"{key} = {value}".rstrip())

    def finish(section: str | None, seen: set[str]) -> None:
        if section is None:
            return
        extra = [k for (s, k) in list(cam) + list(overrides) if s == section and k not in seen]
        for k in dict.fromkeys(extra):
            comments, value = cam.get((section, k), ([], overrides.get((section, k), ("", ""))[0]))
            emit(section, k, comments, value)
            seen.add(k)

    section: str | None = None
    seen: set[str] = set()
    done_sections: set[str] = set()
    for s, comments, key, value in b_blocks:
        if key is None:
            finish(section, seen)
            out.append("")
            out.append(f"[{s}]")
            section, seen = s, set()
            done_sections.add(s)
            continue
        emit(s, key, comments, value)
        seen.add(key)
    finish(section, seen)
    for s in dict.fromkeys([s for (s, _) in list(cam) + list(overrides) if s not in done_sections]):
        out.append("")
        out.append(f"[{s}]")
        seen = set()
        finish(s, seen)

    text = "\n".join(out) + "\n"
    got = read_ini(text, "merged")
    if got != expected:
        raise MergeError(f"merging {board_name} and {camera_name} went wrong: {got} != {expected}")
    return text


def parse_set(items: list[str]) -> dict[tuple[str, str], tuple[str, str]]:
    result = {}
    for item in items:
        m = re.fullmatch(r"(\w+)\.(\w+)=(.*)", item)
        if not m:
            raise MergeError(f"--set {item!r}: expected section.key=value")
        result[(m.group(1), m.group(2))] = (m.group(3), "--set")
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("board", type=Path)
    parser.add_argument("camera", type=Path)
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    parser.add_argument("-o", "--out", type=Path, help="output file (default: stdout)")
    args = parser.parse_args(argv)
    try:
        text = merge_text(args.board.read_text(), args.camera.read_text(), board_name=str(args.board),
                          camera_name=str(args.camera), overrides=parse_set(args.set))
    except (MergeError, OSError) as err:
        print(f"merge_ini: {err}", file=sys.stderr)
        return 2
    if args.out:
        args.out.write_text(text)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Merge a board profile and a camera profile into the one INI file the runtime reads.

  python scripts/merge_ini.py firmware_cfg/boards/rpi5.ini firmware_cfg/cameras/boson-640.ini \
      [--set model.sra_precision=int8 ...] [-o ftedge.ini]

Three layers: firmware_cfg/service.ini (every key, commented: what an installed service runs
with on any board), the board profile over it (only what differs on that board: precision,
threads), then the camera profile.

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

# The settings every board's service shares; a board profile lists only what differs.
SERVICE = Path(__file__).resolve().parents[1] / "firmware_cfg" / "service.ini"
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


def _overlay(base: str, top: str, top_name: str, head: list[str],
             overrides: dict[tuple[str, str], tuple[str, str]]) -> str:
    """base's text with each key `top` sets taken from top (its comment and value), top's keys
    that base lacks appended to their section, then `overrides`; `head` opens the file."""
    _, b_blocks = _blocks(base)
    _, t_blocks = _blocks(top)
    cam = {(s, k): (comments, v) for s, comments, k, v in t_blocks if k is not None}
    out = list(head)

    def emit(section: str, key: str, comments: list[str], value: str) -> None:
        if (section, key) in overrides:
            value, why = overrides[(section, key)]
            comments = [*comments, f"; set by make bundle: {why}"]
        elif (section, key) in cam:
            comments, value = cam[(section, key)]
            comments = comments or [f"; from {top_name}"]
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
    return "\n".join(out) + "\n"


def _checked(text: str, layers: list[dict[str, dict[str, str]]], what: str) -> str:
    """text, after checking it reads as the plain dictionary merge of the layers."""
    expected: dict[str, dict[str, str]] = {}
    for layer in layers:
        for s, kv in layer.items():
            expected.setdefault(s, {}).update(kv)
    got = read_ini(text, "merged")
    if got != expected:
        raise MergeError(f"merging {what} went wrong: {got} != {expected}")
    return text


def board_profile(service: str, board: str, *, service_name: str = "service.ini",
                  board_name: str = "board.ini") -> str:
    """A board's complete profile: the shared service settings with the board's keys (it lists
    only what differs on that board) in their place."""
    b_head, _ = _blocks(board)
    s_head, _ = _blocks(service)
    head = [*b_head, ";", f"; ---- the shared service settings ({service_name}), with this board's keys ----",
            *s_head]
    text = _overlay(service, board, board_name, head, {})
    return _checked(text, [read_ini(service, service_name), read_ini(board, board_name)],
                    f"{service_name} and {board_name}")


def merge_text(board: str, camera: str, *, board_name: str = "board.ini", camera_name: str = "camera.ini",
               overrides: dict[tuple[str, str], tuple[str, str]] | None = None) -> str:
    """board: a complete board profile (board_profile); overrides: (section, key) -> (value,
    why) applied after the camera."""
    board_d, camera_d = read_ini(board, board_name), read_ini(camera, camera_name)
    overrides = overrides or {}
    b_head, _ = _blocks(board)
    c_head, _ = _blocks(camera)
    head = [f"; /etc/ftedge/ftedge.ini, made by `make bundle` from {board_name} (board) with",
            f"; {camera_name} (camera) merged over it: the camera's keys replace the board's.",
            "; Edit here, then: sudo systemctl restart ftedge", ";", *b_head, ";",
            f"; ---- camera profile {camera_name} ----", *c_head]
    text = _overlay(board, camera, camera_name, head, overrides)
    forced = {}
    for (s, k), (v, _) in overrides.items():
        forced.setdefault(s, {})[k] = v
    return _checked(text, [board_d, camera_d, forced], f"{board_name} and {camera_name}")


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
    parser.add_argument("board", type=Path, help="board profile (firmware_cfg/boards/<board>.ini)")
    parser.add_argument("camera", type=Path, help="camera profile (firmware_cfg/cameras/<camera>.ini)")
    parser.add_argument("--service", type=Path, default=SERVICE,
                        help="the shared service settings the board profile amends (default: %(default)s)")
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    parser.add_argument("-o", "--out", type=Path, help="output file (default: stdout)")
    args = parser.parse_args(argv)
    try:
        board = board_profile(args.service.read_text(), args.board.read_text(), service_name=str(args.service),
                              board_name=str(args.board))
        text = merge_text(board, args.camera.read_text(), board_name=str(args.board),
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

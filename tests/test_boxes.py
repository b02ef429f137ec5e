"""One box syntax in every command, the C runtime's: "x y w h" or "x,y,w,h"."""

from __future__ import annotations

import argparse

import pytest

from ftedge.boxes import parse_box


@pytest.mark.parametrize("text", ["10 20.5 30 40", " 10  20.5 30 40 ", "10,20.5,30,40", "10, 20.5 ,30 , 40"])
def test_both_forms_give_the_same_box(text: str) -> None:
    assert parse_box(text) == [10.0, 20.5, 30.0, 40.0]


@pytest.mark.parametrize("text", ["10 20 30", "10 20 30 40 50", "10,20 30,40", "10,20,30,40,", "10 20 0 40",
                                  "10 20 30 -1", "nan 0 10 10", "0 0 inf 10", "a b c d", ""])
def test_anything_else_is_refused_with_the_syntax(text: str) -> None:
    with pytest.raises(argparse.ArgumentTypeError, match=r'"x y w h" or x,y,w,h'):
        parse_box(text)


def test_the_commands_that_take_a_box_use_it(capsys: pytest.CaptureFixture[str]) -> None:
    from ftedge.calib.collect import main as calib_main
    from ftedge.compare.cli import build_parser as compare_parser

    assert compare_parser().parse_args(["--y4m", "f.y4m", "--init", "1,2,3,4"]).init == [1.0, 2.0, 3.0, 4.0]
    assert compare_parser().parse_args(["--y4m", "f.y4m", "--init", "1 2 3 4"]).init == [1.0, 2.0, 3.0, 4.0]
    with pytest.raises(SystemExit) as stop:
        calib_main(["--video", "v.mp4", "--init", "1 2 3"])
    assert stop.value.code == 2 and '"x y w h" or x,y,w,h' in capsys.readouterr().err

"""Result files: the toolkit's JSON beside the txt, read back as the toolkit reads them."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from ftedge.eval import results_io
from ftedge.eval.evaluate import evaluate, main as evaluate_main
from ftedge.eval.results_io import ResultsError, read_results, write_results
from ftedge.tracker.core import FrameResult


def frame(box: list[float], absent: bool = False) -> FrameResult:
    return FrameResult(box, 0.9, 0.8, 6.0, True, False, absent)


ROWS = [frame([1.0, 2.0, 3.0, 4.0]), frame([5.12345, 6.0, 7.0, 8.0], absent=True), frame([9.0, 10.0, 11.0, 12.0])]


def test_writer_puts_absence_in_the_json_and_the_held_box_in_the_txt(tmp_path: Path) -> None:
    write_results(tmp_path, "s", ROWS, [0.0, 0.01, 0.02])
    assert json.loads((tmp_path / "s.json").read_text()) == {"res": [[1.0, 2.0, 3.0, 4.0], [], [9.0, 10.0, 11.0, 12.0]]}
    # the txt keeps the box the tracker holds, as the official pipeline writes a box every frame
    assert (tmp_path / "s.txt").read_text().splitlines() == ["1.000,2.000,3.000,4.000", "5.123,6.000,7.000,8.000",
                                                             "9.000,10.000,11.000,12.000"]
    frames = (tmp_path / "s_frames.csv").read_text().splitlines()
    assert frames[0].split(",") == list(results_io.FRAME_FIELDS) and frames[2].split(",")[1] == "5.123"  # the held box
    assert frames[2].split(",")[results_io.FRAME_FIELDS.index("absent")] == "1" and len((tmp_path / "s_time.txt").read_text().splitlines()) == 3
    r = read_results(tmp_path, "s")
    assert r.source.name == "s.json" and r.empty.tolist() == [False, True, False]
    np.testing.assert_array_equal(r.boxes[1], [0, 0, 0, 0])
    np.testing.assert_array_equal(r.rows[1], [5.123, 6, 7, 8])  # what pytracking reads
    t = read_results(tmp_path, "s", txt_only=True)
    assert t.source.name == "s.txt" and not t.empty.any() and t.rows is t.boxes


def test_json_and_txt_of_different_lengths_are_refused(tmp_path: Path) -> None:
    write_results(tmp_path, "s", ROWS, [0.0, 0.01, 0.02])
    (tmp_path / "s.txt").write_text("1,2,3,4\n")
    with pytest.raises(ResultsError, match=r"s\.txt: 1 rows but s\.json has 3 entries"):
        read_results(tmp_path, "s")


def test_json_only_results_give_pytracking_the_boxes(tmp_path: Path) -> None:
    (tmp_path / "s.json").write_text('{"res": [[1, 2, 3, 4], []]}')
    r = read_results(tmp_path, "s")
    assert r.rows is None and r.empty.tolist() == [False, True]
    with pytest.raises(ResultsError, match=r"s\.txt missing"):
        read_results(tmp_path, "s", txt_only=True)


def test_txt_only_results_never_report_absence(tmp_path: Path) -> None:
    (tmp_path / "s.txt").write_text("1,2,3,4\n0,0,0,0\n\n9\t10\t11\t12\n")
    r = read_results(tmp_path, "s")
    assert r.source.name == "s.txt" and not r.empty.any()
    np.testing.assert_array_equal(r.boxes, [[1, 2, 3, 4], [0, 0, 0, 0], [9, 10, 11, 12]])


def test_a_txt_holding_json_is_read_as_json(tmp_path: Path) -> None:
    (tmp_path / "s.txt").write_text('{"res": [[1, 2, 3, 4], [], [0]]}')
    assert read_results(tmp_path, "s").empty.tolist() == [False, True, True]  # 0 or 1 values: absent


@pytest.mark.parametrize(("file", "text", "message"), [
    ("s.json", '{"res": [[1, 2, 3]]}', r"s\.json: res\[0\] must be \[x, y, w, h\] or \[\]"),
    ("s.json", '{"boxes": []}', r"s\.json: not the toolkit's JSON"),
    ("s.json", '{"res": [[1, 2, "a", 4]]}', r"s\.json: res\[0\] is not a list of numbers"),
    ("s.txt", "1,2,3,4\n1,2,3\n", r"s\.txt: line 2 has 3 values"),
    ("s.txt", "1,2,nan,4\n", r"s\.txt: line 1 holds a non-finite value"),
])
def test_malformed_files_name_the_file(tmp_path: Path, file: str, text: str, message: str) -> None:
    (tmp_path / file).write_text(text)
    with pytest.raises(ResultsError, match=message):
        read_results(tmp_path, "s")


def test_missing_results_say_so(tmp_path: Path) -> None:
    with pytest.raises(ResultsError, match="no results for sequence s"):
        read_results(tmp_path, "s")


def test_toolkit_layout(tmp_path: Path) -> None:
    write_results(tmp_path / "r", "s", ROWS, [0.0, 0.01, 0.02])
    (tmp_path / "r" / "other.txt").write_text("1,2,3,4\n")
    (tmp_path / "r" / "s_summary.json").write_text("{}")
    assert results_io.main(["toolkit", str(tmp_path / "r"), str(tmp_path / "tk")]) == 0
    assert json.loads((tmp_path / "tk" / "s.txt").read_text())["res"][1] == []
    assert json.loads((tmp_path / "tk" / "other.txt").read_text()) == {"res": [[1.0, 2.0, 3.0, 4.0]]}
    assert (tmp_path / "tk" / "times" / "s_time.txt").is_file()
    assert sorted(p.name for p in (tmp_path / "tk").glob("*.txt")) == ["other.txt", "s.txt"]


def test_runtime_lines_go_through_the_same_writer(tmp_path: Path) -> None:
    lines = [{"seq": 0, "state": "init", "box": [1, 2, 3, 4]},
             {"seq": 1, "state": "track", "box": [2, 2, 3, 4], "presence": 0.1, "peak": 0.2, "factor": 8.0,
              "atm": False, "hann": False, "absent": True, "ms": {"total": 12.0}},
             {"seq": 3, "state": "track", "box": [3, 2, 3, 4], "presence": 0.9, "peak": 0.9, "factor": 6.0,
              "atm": True, "hann": True, "absent": False, "ms": {"total": 10.0}},
             {"summary": {"frames": 3}}]
    src = tmp_path / "frames.jsonl"
    src.write_text("".join(json.dumps(line) + "\n" for line in lines))
    assert results_io.main(["runtime-lines", str(src), "--name", "b", "--out", str(tmp_path / "out")]) == 0
    # frame 3 was never seen (dropped): it keeps frame 2's result, absence included
    assert json.loads((tmp_path / "out" / "b.json").read_text()) == {"res": [[1, 2, 3, 4], [], [], [3, 2, 3, 4]]}
    assert (tmp_path / "out" / "b.txt").read_text().splitlines()[2] == "2.000,2.000,3.000,4.000"
    assert (tmp_path / "out" / "b_time.txt").read_text().split() == ["0.00000000", "0.01200000", "0.00000000",
                                                                      "0.01000000"]


def test_runtime_lines_bad_input_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src = tmp_path / "frames.jsonl"
    src.write_text("not json\n")
    assert results_io.main(["runtime-lines", str(src), "--name", "b", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"ftedge.eval.results_io: {src}: not ftedge-runtime JSON lines") and "\n" not in err
    assert not (tmp_path / "out").exists()


def test_evaluate_cli_names_the_malformed_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "demo_0000.txt").write_text("1,2,3\n")
    assert evaluate_main([str(folder), "--split", "demo", "--limit", "1", "--out", str(tmp_path / "eval")]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"ftedge.eval.evaluate: {folder / 'demo_0000.txt'}: line 1 has 3 values, expected x,y,w,h"
    assert not (tmp_path / "eval").exists()


TWO_FRAMES = [("s", [1, 0], [[0.0, 0.0, 10.0, 10.0], []], ["FM"])]  # present, then absent


def test_txt_only_scores_the_held_box_where_the_json_says_absent(tmp_path: Path) -> None:
    """The same folder scored both ways: the JSON's [] answers the absent frame (SA 1 there),
    the txt's held box does not (SA 0); AUC and P count an absent frame the same either way."""
    write_results(tmp_path, "s", [frame([0.0, 0.0, 10.0, 10.0]), frame([0.0, 0.0, 10.0, 10.0], absent=True)],
                  [0.0, 0.01])
    (both,), (txt,) = evaluate(tmp_path, TWO_FRAMES), evaluate(tmp_path, TWO_FRAMES, txt_only=True)
    assert both.sa == 1.0 and txt.sa == 0.5
    assert (both.auc, both.p20, both.pnorm) == (txt.auc, txt.p20, txt.pnorm) == (pytest.approx(0.5 * 20 / 21), 1.0, 1.0)


def test_a_sequence_without_any_target_scored_from_files(tmp_path: Path) -> None:
    labels = [("gone", [0, 0, 0], [[], [], []], ["OC"])]
    write_results(tmp_path, "gone", [frame([5.0, 5.0, 4.0, 4.0]), frame([5.0, 5.0, 4.0, 4.0], absent=True),
                                     frame([5.0, 5.0, 4.0, 4.0], absent=True)], [0.0, 0.01, 0.02])
    (s,), (t,) = evaluate(tmp_path, labels), evaluate(tmp_path, labels, txt_only=True)
    # nothing to overlap: AUC 0; every frame a centre hit: P 1, Pnorm 1; SA: the two [] of three
    assert (s.auc, s.p20, s.pnorm, s.present_frames) == (0.0, 1.0, 1.0, 0) and s.sa == pytest.approx(2 / 3)
    assert (t.auc, t.p20, t.pnorm) == (0.0, 1.0, 1.0) and t.sa == 0.0  # the txt answers no frame as absent


@pytest.mark.parametrize(("files", "message"), [
    # a JSON is there, but --txt-only reads the txt alone
    ({"demo_0000.json": '{"res": [[1, 2, 3, 4]]}'},
     r": no results for sequence demo_0000 \(demo_0000\.txt missing\); track it first"),
    ({"demo_0000.txt": "1,2,3,4\n5,6,7,8\n"}, r"/demo_0000\.txt: 2 result entries for \d+ labelled frames"),
    ({"demo_0000.txt": "1,2,3,4\n1,2,inf,4\n"}, r"/demo_0000\.txt: line 2 holds a non-finite value.*"),
])
def test_txt_only_cli_errors_are_one_line_naming_the_file(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                           files: dict[str, str], message: str) -> None:
    folder = tmp_path / "mine"
    folder.mkdir()
    for name, text in files.items():
        (folder / name).write_text(text)
    argv = [str(folder), "--split", "demo", "--limit", "1", "--txt-only", "--out", str(tmp_path / "eval")]
    assert evaluate_main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert re.fullmatch(rf"ftedge\.eval\.evaluate: {re.escape(str(folder))}{message}", err) and "\n" not in err, err
    assert not (tmp_path / "eval").exists()


def test_help() -> None:
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-m", "ftedge.eval.results_io", "--help"], capture_output=True, text=True)
    assert done.returncode == 0 and "toolkit" in done.stdout and "runtime-lines" in done.stdout

"""Re-detection in the C runtime (runtime/src/redetect.c, proposals.c, blob.c) against the Python
reference (ftedge.tracker.core.ReferenceTracker, ftedge.tracker.proposals, ftedge.tracker.auto_init),
under ASan/UBSan:

  - the full-frame detector is bit-exact (same peaks, same scores to the last bit, same order) on
    crafted and real frames, and automatic initialisation gives the same box on both sides;
  - in the fixed mode (no budget in force) the runtime makes the reference's decisions on a clip
    where re-detection scans and accepts: the same candidates per frame in the same order, the
    same accepted frames, boxes within 0.01 px, for the manifest's settings and for [redetect]
    overrides that take the confirmation path;
  - bad settings are refused with one line naming the key (manifest and INI), exit status 2;
  - under a latency budget, verifications run only while one more fits by the runtime's own
    estimate (whether frames then end in time is a timing, measured by ftedge.compare), and the
    reference given the same verification counts makes the same decisions;
  - the summary's counts are the lines'; the live view shows the state and the candidates."""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from conftest import REPO
from ftedge import run_runtime as runtime
from ftedge.datasets import Sequence, synthetic_sequence
from ftedge.manifest import load_manifest
from ftedge.synth.splits import split_specs
from ftedge.tracker.agc import PercentileAgc
from ftedge.tracker.auto_init import auto_init_box
from ftedge.tracker.backends import OnnxBackend
from ftedge.tracker.core import FrameResult, ReferenceTracker, TrackerConfig
from ftedge.tracker.proposals import propose
from ftedge.tracker.redetect import RedetectConfig
from ftedge.y4m import write_y4m

from export_copies import edited_copy

FRAMES = 40  # val_0001: the default model loses the drone from frame 5 on and re-acquires it
# Every key written out, so the clip's scans do not depend on the defaults of the day.
SECTION = {"enabled": True, "trigger": 2, "per_frame": 2, "peaks": 8, "coverage": 2, "tophat": 15,
           "min_contrast": 8, "factor": 6.0, "radius": 2.5, "accept_presence": 0.0, "accept_peak": 0.5,
           "size_ratio": 2.0, "confirm": 1, "about": "tests/test_runtime_redetect.py"}
# Overrides through [redetect] that make a pass wait for a second frame: on this clip frames 7
# and 33 accept a candidate confirmed at its own box.
CONFIRMING = {"confirm": 2, "accept_peak": 0.3, "size_ratio": 3.0}
# The shipped verification crop and threshold (REDETECT_DEFAULTS), the crop wider than SRA's.
WIDE = {"factor": 8.0, "accept_peak": 0.4}
SANITIZER_MARKS = ("ERROR: AddressSanitizer", "LeakSanitizer", "runtime error:")


def sanitizer_clean(stderr: str) -> bool:
    return not any(mark in stderr for mark in SANITIZER_MARKS)


@pytest.fixture(scope="module")
def build() -> Path:
    return runtime.build(sanitize=True)


@pytest.fixture(scope="module")
def default_model(request: pytest.FixtureRequest) -> Path:
    """artifacts/vitn (the default model, `make export`), or the same export made here."""
    own = REPO / "artifacts" / "vitn"
    if (own / "manifest.json").is_file() and (own / "sra.fp32.onnx").is_file():
        return own
    return request.getfixturevalue("default_export")


@pytest.fixture(scope="module")
def model(default_model: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The default model with re-detection on (SECTION), graphs linked."""
    return edited_copy(default_model, tmp_path_factory.mktemp("rd") / "model",
                       lambda m: m.__setitem__("redetect", dict(SECTION)))


@pytest.fixture(scope="module")
def clip(tmp_path_factory: pytest.TempPathFactory) -> tuple[Sequence, Path]:
    seq = synthetic_sequence(split_specs("val", 2)[1])
    frames = [f for _, f in zip(range(FRAMES), seq.frames())]
    short = Sequence(seq.name, seq.exist[:FRAMES], seq.gt_rect[:FRAMES], lambda: iter(frames), [], seq.fps)
    path = tmp_path_factory.mktemp("rd-clip") / "val_0001.y4m"
    write_y4m(path, frames, seq.fps)
    return short, path


def ini(tmp_path: Path, values: dict[str, Any]) -> list[str]:
    if not values:
        return []
    path = tmp_path / "redetect.ini"
    path.write_text("[redetect]\n" + "".join(f"{k} = {v}\n" for k, v in values.items()))
    return ["--config", str(path)]


class Reference:
    """The reference tracker on the clip, with the verifications of each frame."""

    def __init__(self, model: Path, seq: Sequence, use_atm: list[bool] | bool,
                 verifications: list[int] | None = None, **overrides: Any) -> None:
        backend = OnnxBackend(model, "fp32", threads=2)
        self.tracker = ReferenceTracker(backend, TrackerConfig.from_manifest(backend.manifest),
                                        RedetectConfig.from_manifest(backend.manifest, **overrides))
        frames = seq.frames()
        self.tracker.initialize(next(frames), seq.init_box)
        self.results: list[FrameResult] = []
        self.candidates: list[list[tuple[float, float, bool]]] = []
        for i, frame in enumerate(frames):
            atm = use_atm[i] if isinstance(use_atm, list) else use_atm
            self.results.append(self.tracker.track(frame, atm, None if verifications is None else verifications[i]))
            self.candidates.append([(round(v.centre[0], 2), round(v.centre[1], 2), v.passed)
                                    for v in self.tracker.verifications])


def tracked_lines(run: runtime.RuntimeRun) -> list[dict]:
    lines = run.frames[1:]
    assert run.frames[0]["state"] == "init" and all(f["state"] == "track" for f in lines)
    return lines


def assert_same_decisions(lines: list[dict], ref: Reference) -> None:
    assert len(lines) == len(ref.results)
    for i, (f, r, cands) in enumerate(zip(lines, ref.results, ref.candidates), start=1):
        rd = f["redetect"]
        got = [(c[0], c[1], c[2]) for c in rd["candidates"]]
        assert got == cands, (i, got, cands)
        assert (rd["state"] == "scan", rd["verified"], rd["accepted"]) == (r.scan, r.verified, r.reacquired), (i, rd)
        assert (f["absent"], f["factor"], f["hann"], f["atm"]) == (r.absent, r.factor, r.hann, r.atm_used), i
        assert np.abs(np.array(f["box"]) - r.box).max() <= 0.01, (i, f["box"], r.box)
        assert abs(f["presence"] - r.presence) <= 1e-5 and abs(f["peak"] - r.peak_score) <= 1e-5, i


def assert_summary_matches_lines(run: runtime.RuntimeRun, lines: list[dict]) -> None:
    s = run.summary["redetect"]
    scan = [f for f in lines if f["redetect"]["state"] == "scan"]
    assert s["scan_frames"] == len(scan)
    assert s["verifications"] == sum(f["redetect"]["verified"] for f in lines)
    assert s["verifications"] == sum(len(f["redetect"]["candidates"]) for f in lines)
    assert s["accepted"] == sum(f["redetect"]["accepted"] for f in lines)
    assert s["scan_share"] == pytest.approx(len(scan) / run.summary["tracked"], abs=1e-4)
    assert run.summary["ms"]["redetect"]["count"] == sum(f["redetect"]["verified"] > 0 for f in lines)
    # a frame that starts with a scan under way (the last one scanned, accepted nothing) runs no ATM;
    # only scan frames verify
    under_way = [f for prev, f in zip(lines, lines[1:])
                 if prev["redetect"]["state"] == "scan" and not prev["redetect"]["accepted"]]
    assert under_way and not any(f["atm"] for f in under_way)
    assert all(f["redetect"]["verified"] == 0 and f["ms"]["redetect"] < 1.0 for f in lines if f not in scan)
    assert {f["redetect"]["state"] for f in lines} <= {"idle", "wait", "scan"}


# --- the detector and automatic initialisation -------------------------------------------------

def proposals_tool(build: Path, tmp_path: Path, grey: np.ndarray, *args: str) -> list[str]:
    raw = tmp_path / "frame.raw"
    grey.tofile(raw)
    cmd = [str(build / "tests" / "proposals_tool"), args[0], str(grey.shape[1]), str(grey.shape[0]), str(raw),
           *args[1:]]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and sanitizer_clean(done.stderr), done.stderr
    return done.stdout.splitlines()


def crafted_frame(seed: int = 0, shape: tuple[int, int] = (240, 320)) -> np.ndarray:
    """Noisy sky, a large warm patch (glare), a small hot drone, a small cold one, a bright edge."""
    rng = np.random.default_rng(seed)
    frame = np.clip(rng.normal(90, 3, shape), 0, 255)
    frame[150:215, 20:90] += 70  # glare: large, not compact
    frame[60:64, 200:206] += 120  # the drone, 6 x 4
    frame[170:173, 250:254] -= 60  # a cold one
    frame[:, 300:] += 40  # an edge along the right
    return np.clip(frame, 0, 255).astype(np.uint8)


def real_frames() -> list[np.ndarray]:
    out = []
    for i in (0, 1, 9):
        seq = synthetic_sequence(split_specs("val", 10)[i])
        agc, frames = PercentileAgc(), seq.frames()
        out += [agc(next(frames)), agc(next(frames))]
    return out


def test_detector_is_bit_exact_with_the_reference(build: Path, tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    frames = [crafted_frame(), crafted_frame(2, (97, 131)), rng.integers(0, 256, (40, 23), dtype=np.uint8),
              rng.integers(0, 256, (1, 9), dtype=np.uint8), *real_frames()]
    compared = 0
    for grey in frames:
        h, w = grey.shape
        for window, contrast, count, near, radius in [(15, 8, 8, None, 0.0), (3, 0, 60, None, 0.0),
                                                      (63, 20, 5, None, 0.0), (15, 8, 10, (w / 3 + 0.25, h / 2), 40.5),
                                                      (7, 1, 400, (3.5, 3.5), 0.0)]:
            args = ["propose", str(count), str(window), str(contrast)]
            if near:
                args += [repr(near[0]), repr(near[1]), repr(radius)]
            got = [line.split() for line in proposals_tool(build, tmp_path, grey, *args)]
            want = propose(grey, count, window, contrast, near, radius)
            assert [(int(x), int(y), float(s), int(c), bool(int(hot))) for x, y, s, c, hot in got] == \
                [(p.x, p.y, p.score, p.contrast, p.hot) for p in want], (grey.shape, window, near)
            compared += len(want)
    assert compared > 300  # the frames have peaks to compare


def test_auto_init_gives_the_references_box(build: Path, model: Path, tmp_path: Path) -> None:
    def covers(box: list[float] | None, x0: int, y0: int, x1: int, y1: int) -> bool:
        assert box is not None
        x, y, w, h = box
        return x <= x0 and y <= y0 and x + w >= x1 and y + h >= y1 and w <= x1 - x0 + 4 and h <= y1 - y0 + 4

    frames = [crafted_frame(), crafted_frame(5)]
    frames[1][170:173, 250:254] = 90  # the second frame without its cold blob
    # a small blob, never the glare or the edge: the cold one ranks first, then the hot drone
    assert covers(auto_init_box(frames[0]), 250, 170, 254, 173)
    assert covers(auto_init_box(frames[1]), 200, 60, 206, 64)
    for grey in frames:
        got = proposals_tool(build, tmp_path, grey, "autoinit", "15", "8")
        assert [float(v) for v in got[0].split()] == auto_init_box(grey)
    # through the runtime, on an 8-bit file (no AGC): the init line holds the same box
    source = tmp_path / "crafted.y4m"
    write_y4m(source, [frames[0]] * 2, 10)
    out = tmp_path / "frames.jsonl"
    done = subprocess.run([str(build / "ftedge-runtime"), "--model", str(model), "--source", str(source),
                           "--auto-init", "--output", str(out), "--control", "none", "--status-interval", "0"],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0 and sanitizer_clean(done.stderr), done.stderr
    first = json.loads(out.read_text().splitlines()[0])
    assert first["state"] == "init" and first["box"] == auto_init_box(frames[0])
    assert proposals_tool(build, tmp_path, np.full((50, 60), 90, np.uint8), "autoinit", "15", "8") == ["none"]


# --- parity in the fixed mode -------------------------------------------------------------------

@pytest.mark.parametrize("atm, overrides", [("on", {}), ("off", CONFIRMING), ("on", WIDE)],
                         ids=["manifest", "ini-confirm", "ini-wide"])
def test_fixed_mode_makes_the_references_decisions(build: Path, model: Path, clip: tuple[Sequence, Path],
                                                   tmp_path: Path, atm: str, overrides: dict[str, Any]) -> None:
    seq, source = clip
    ref = Reference(model, seq, atm == "on", **overrides)
    scans = [i for i, r in enumerate(ref.results, start=1) if r.scan]
    accepted = [i for i, r in enumerate(ref.results, start=1) if r.reacquired]
    # the clip exercises what it should: scans, acceptances, and with CONFIRMING the confirmations
    assert len(scans) >= 15 and len(accepted) >= (1 if overrides == WIDE else 2), (scans, accepted)
    if overrides == CONFIRMING:
        assert accepted == [7, 33]
    run = runtime.run_runtime(build, model, source, seq.init_box, FRAMES, atm=atm, sanitize=True,
                              extra=ini(tmp_path, overrides))
    assert sanitizer_clean(run.stderr), run.stderr
    lines = tracked_lines(run)
    assert_same_decisions(lines, ref)
    assert_summary_matches_lines(run, lines)
    assert run.summary["redetect"]["scans"] == ref.tracker.rd.scans
    assert [i for i, f in enumerate(lines, start=1) if f["redetect"]["accepted"]] == accepted
    # the Python side of the runtime reads the same fields
    results, _, seen = runtime.frame_results(run, FRAMES)
    assert all(seen)
    assert [(r.scan, r.verified, r.reacquired) for r in results] == \
        [(r.scan, r.verified, r.reacquired) for r in ref.results]


def test_redetect_flag_turns_it_off(build: Path, model: Path, clip: tuple[Sequence, Path]) -> None:
    seq, source = clip
    run = runtime.run_runtime(build, model, source, seq.init_box, 12, sanitize=True, redetect="off",
                              extra=["--frames", "12"])
    assert {f["redetect"]["state"] for f in run.frames} == {"off"}
    assert run.summary["redetect"] == {"scans": 0, "accepted": 0, "scan_frames": 0, "scan_share": 0.0,
                                       "verifications": 0}
    ref = Reference(model, Sequence(seq.name, seq.exist[:12], seq.gt_rect[:12],
                                    lambda: (f for _, f in zip(range(12), seq.frames())), [], seq.fps),
                    True, enabled=False)
    assert np.abs(np.array([f["box"] for f in run.frames[1:]]) - [r.box for r in ref.results]).max() <= 1e-4


# --- settings ----------------------------------------------------------------------------------

MANIFEST_ERRORS = {
    "trigger 0": ({"trigger": 0}, "redetect.trigger"),
    "even top-hat": ({"tophat": 14}, "redetect.tophat"),
    "nothing to visit": ({"peaks": 0, "coverage": 0}, "redetect.peaks"),
    "peak above 1": ({"accept_peak": 1.5}, "redetect.accept_peak"),
    "size ratio below 1": ({"size_ratio": 0.5}, "redetect.size_ratio"),
    "string trigger": ({"trigger": "5"}, "redetect.trigger has the wrong type"),
    "string enabled": ({"enabled": "yes"}, "redetect.enabled has the wrong type"),
    "null factor": ({"factor": None}, "redetect.factor has null"),
    "negative per_frame": ({"per_frame": -1}, "redetect.per_frame"),
}


def refused(build: Path, model: Path, source: Path, *extra: str) -> str:
    done = subprocess.run([str(build / "ftedge-runtime"), "--model", str(model), "--source", str(source),
                           "--init", "1 1 10 10", "--control", "none", *extra], capture_output=True, text=True,
                          timeout=120)
    assert sanitizer_clean(done.stderr), done.stderr
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1, (done.returncode, done.stderr)
    return lines[0]


@pytest.mark.parametrize("case", list(MANIFEST_ERRORS))
def test_bad_manifest_settings_are_one_line_naming_the_key(build: Path, default_model: Path,
                                                           clip: tuple[Sequence, Path], tmp_path: Path,
                                                           case: str) -> None:
    change, named = MANIFEST_ERRORS[case]
    bad = edited_copy(default_model, tmp_path / "bad", lambda m: m.__setitem__("redetect", {**SECTION, **change}))
    line = refused(build, bad, clip[1])
    assert named in line and "manifest.json" in line, line


def test_a_section_missing_a_key_is_refused_when_enabled_and_absent_is_off(
        build: Path, default_model: Path, clip: tuple[Sequence, Path], tmp_path: Path) -> None:
    partial = {k: v for k, v in SECTION.items() if k != "coverage"}
    model = edited_copy(default_model, tmp_path / "partial", lambda m: m.__setitem__("redetect", partial))
    line = refused(build, model, clip[1])
    assert "redetect.coverage is not set" in line and "[redetect] coverage" in line, line
    # given in the configuration instead, it runs (two frames)
    run = runtime.run_runtime(build, model, clip[1], clip[0].init_box, 2, sanitize=True,
                              extra=[*ini(tmp_path, {"coverage": 2}), "--frames", "2"])
    assert run.frames[-1]["redetect"]["state"] in ("idle", "wait")
    # an export older than re-detection: off, whatever [redetect] sets short of enabling it
    older = edited_copy(default_model, tmp_path / "older", lambda m: m.pop("redetect", None))
    run = runtime.run_runtime(build, older, clip[1], clip[0].init_box, 2, sanitize=True,
                              extra=[*ini(tmp_path, {"trigger": 3}), "--frames", "2"])
    assert run.frames[-1]["redetect"]["state"] == "off"


INI_ERRORS = {
    "trigger 0": ({"trigger": "0"}, "[redetect] trigger"),
    "even top-hat": ({"tophat": "14"}, "[redetect] tophat"),
    "per_frame word": ({"per_frame": "two"}, "[redetect] per_frame"),
    "factor 0": ({"factor": "0"}, "[redetect] factor"),
    "presence above 1": ({"accept_presence": "1.2"}, "[redetect] accept_presence"),
    "bad bool": ({"enabled": "maybe"}, "[redetect] enabled"),
    "unknown key": ({"window": "15"}, "[redetect] window"),
}


@pytest.mark.parametrize("case", list(INI_ERRORS))
def test_bad_ini_settings_are_one_line_naming_the_key(build: Path, model: Path, clip: tuple[Sequence, Path],
                                                      tmp_path: Path, case: str) -> None:
    values, named = INI_ERRORS[case]
    line = refused(build, model, clip[1], *ini(tmp_path, values))
    assert named in line and "redetect.ini:" in line, line


def test_rules_between_the_manifest_and_the_ini_and_the_flag(build: Path, default_model: Path,
                                                             clip: tuple[Sequence, Path], tmp_path: Path) -> None:
    # the manifest visits no cells, the INI no peaks: refused together, naming the keys
    model = edited_copy(default_model, tmp_path / "no-cells",
                        lambda m: m.__setitem__("redetect", {**SECTION, "coverage": 0}))
    line = refused(build, model, clip[1], *ini(tmp_path, {"peaks": 0}))
    assert "redetect.peaks 0 + redetect.coverage 0" in line and "[redetect]" in line, line
    line = refused(build, model, clip[1], "--redetect", "sometimes")
    assert line.startswith("ftedge: --redetect: 'sometimes'"), line


# --- the budget ---------------------------------------------------------------------------------

def test_budget_gives_verifications_only_the_spare_time(build: Path, model: Path, clip: tuple[Sequence, Path],
                                                        tmp_path: Path) -> None:
    seq, source = clip
    most = 4
    extra = ini(tmp_path, {"per_frame": most})

    def auto(budget_ms: float) -> tuple[runtime.RuntimeRun, list[dict]]:
        run = runtime.run_runtime(build, model, source, seq.init_box, FRAMES, atm="auto", budget_ms=budget_ms,
                                  sanitize=True, extra=extra)
        assert sanitizer_clean(run.stderr), run.stderr
        return run, tracked_lines(run)

    # A budget no verification fits: scan frames verify nothing (ATM may still run elsewhere).
    run, lines = auto(1.0)
    scan = [f for f in lines if f["redetect"]["state"] == "scan"]
    assert scan and all(f["redetect"]["verified"] == 0 and f["redetect"]["need_ms"] > 1.0 for f in scan)
    assert_summary_matches_lines(run, lines)
    # One that fits them all: per_frame (the maximum) on every scan frame.
    run, lines = auto(100000.0)
    assert all(f["redetect"]["verified"] == most for f in lines if f["redetect"]["state"] == "scan")
    # In between: the detector pass and about one verification fit; measured here from the run above.
    busy = [f for f in lines if f["redetect"]["verified"]]
    spent = np.median([f["ms"]["total"] - f["ms"]["redetect"] for f in busy])
    detector = np.median([f["redetect"]["detect_ms"] for f in busy if f["redetect"]["detect_ms"] > 0])
    one = np.median([(f["ms"]["redetect"] - f["redetect"]["detect_ms"]) / f["redetect"]["verified"] for f in busy])
    # each estimate is its mean plus 4 mean deviations: this leaves room for the pass and 2 or 3 of 4
    budget = float(spent + 1.5 * detector + 2.5 * one)
    run, lines = auto(budget)
    assert_summary_matches_lines(run, lines)
    scan = [f for f in lines if f["redetect"]["state"] == "scan"]
    counts = [f["redetect"]["verified"] for f in scan]
    # How many fit here depends on the machine's load (the clean-clone run at 1dd2654 fitted none on
    # its loaded cores), so the in-between budget checks the rule, not a count.
    assert scan and all(0 <= c <= most for c in counts), (budget, counts)
    for f in scan:  # the rule, frame by frame: stopped early only when one more did not fit
        need, verified = f["redetect"]["need_ms"], f["redetect"]["verified"]
        if abs(need - budget) > 5e-4:
            assert (need <= budget) == (verified == most), (budget, f)
    # Whether the frames then end within the budget depends on the verification costing no more
    # than its estimate, i.e. on the machine's load: a timing, measured by the benchmark
    # (`ftedge.compare`'s auto-frame-rd: over-budget frames and e2e p95 against the budget,
    # docs/results/2026-12-24-redetect.md), not asserted here. The clean-clone CI run at 313a2a5
    # failed such an assertion by 1.9 ms on one frame on its 2 loaded cores.
    # Given the same verification counts and ATM decisions, the reference decides the same.
    ref = Reference(model, seq, [f["atm"] for f in lines], [f["redetect"]["verified"] for f in lines],
                    per_frame=most)
    assert_same_decisions(lines, ref)


# --- the live view ------------------------------------------------------------------------------

def test_live_view_shows_the_state_and_the_candidates(build: Path, micro_export: Path, tmp_path: Path) -> None:
    from test_runtime_http import Live, request, wait_for

    seq = synthetic_sequence(split_specs("val", 1)[0])
    source = tmp_path / "drone.y4m"
    write_y4m(source, [f for _, f in zip(range(5), seq.frames())], 10)

    def edit(m: dict) -> None:  # nearly every frame lost (t_score 0.6 on the micro model): scans
        m["sra"]["t_score"] = 0.6
        m["redetect"] = {**SECTION, "accept_peak": 1.0}

    model = edited_copy(micro_export, tmp_path / "lost", edit)
    live = Live(build, model, source, tmp_path, "--http", "127.0.0.1:0", "--init", "428 178 38 22", "--atm", "on")
    try:
        request(live, "/frame.jpg")  # a viewer: frames are copied from now on

        def scanning() -> dict | None:
            code, headers, _ = request(live, "/frame.jpg")
            track = json.loads(headers.get("x-ftedge-frame", "{}")) if code == 200 else {}
            rd = track.get("redetect") or {}
            return track if rd.get("state") == "scan" and rd.get("candidates") else None

        track = wait_for(scanning)
        rd = track["redetect"]
        assert rd["verified"] == len(rd["candidates"]) == SECTION["per_frame"]
        assert all(len(c) == 3 and c[2] is False for c in rd["candidates"])  # accept_peak 1: none passes
        code, _, body = request(live, "/status")
        assert code == 200 and json.loads(body)["frame"]["redetect"]["state"] in ("idle", "wait", "scan")
        page = (REPO / "runtime" / "web" / "app.js").read_text()
        assert "candidates" in page and "marker(" in page
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and len(live.frames()) < 8:
            time.sleep(0.1)
    finally:
        live.stop()
    lines = live.frames()
    assert any(f.get("redetect", {}).get("state") == "scan" for f in lines)

"""The C runtime's AGC, crops and decoding (runtime/src/{agc,crop,decode}.c) against the Python
reference, through runtime/tests/pixel_tool.c built with ASan+UBSan.

AGC and crops must be bit-identical (np.array_equal); decoding too, except where glibc's
expf/exp differ from numpy's SIMD exp by a few ulp (scores, softmax): those get a tolerance.
pixel_tool is compiled here from just those files, so the test does not depend on the rest of
runtime/src building.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
from pathlib import Path

import cv2
import numpy as np
import pytest

from ftedge.tracker.agc import AgcConfig, PercentileAgc
from ftedge.tracker.core import softmax
from ftedge.tracker.crop import CropError, sample_target
from ftedge.tracker.decode import clip_box, decode_box, hann_window, map_box_back, score_map

REPO = Path(__file__).resolve().parents[1]
RUNTIME = REPO / "runtime"
SOURCES = [RUNTIME / "tests" / "pixel_tool.c"] + [RUNTIME / "src" / f for f in ("agc.c", "crop.c", "decode.c")]
CFLAGS = ["-std=c11", "-D_GNU_SOURCE", "-Wall", "-Wextra", "-Werror", "-ffp-contract=off", f"-I{RUNTIME / 'src'}"]
SANITIZE = ["-O1", "-g", "-fno-omit-frame-pointer", "-fsanitize=address,undefined", "-fno-sanitize-recover=undefined"]
ENV = dict(os.environ, ASAN_OPTIONS="detect_leaks=1:abort_on_error=0",
           UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1")

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler")


def compile_tool(out: Path, flags: list[str], sources: list[Path] = SOURCES) -> Path:
    subprocess.run(["cc", *CFLAGS, *flags, *map(str, sources), "-lm", "-o", str(out)], check=True)
    return out


@pytest.fixture(scope="session")
def tools(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    build = tmp_path_factory.mktemp("pixel_tool")
    return {"asan": compile_tool(build / "pixel_tool_asan", SANITIZE),
            "release": compile_tool(build / "pixel_tool", ["-O2"])}


def sanitizer_clean(stderr: str) -> bool:
    return "ERROR: " not in stderr and "runtime error" not in stderr


def run(tool: Path, *args: object, stdin: str | None = None) -> str:
    proc = subprocess.run([str(tool), *map(str, args)], input=stdin, capture_output=True, text=True, env=ENV)
    assert sanitizer_clean(proc.stderr), proc.stderr
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def write_pgm(path: Path, image: np.ndarray) -> Path:
    maxval = 255 if image.dtype == np.uint8 else 65535
    data = image.astype(">u2").tobytes() if image.dtype == np.uint16 else image.tobytes()
    path.write_bytes(f"P5\n{image.shape[1]} {image.shape[0]}\n{maxval}\n".encode() + data)
    return path


def read_pgm(path: Path) -> np.ndarray:
    raw = path.read_bytes()
    header = re.match(rb"P5\s+(\d+)\s+(\d+)\s+255\s", raw)  # one whitespace ends the header
    assert header, raw[:20]
    w, h = int(header[1]), int(header[2])
    return np.frombuffer(raw, dtype=np.uint8, offset=header.end()).reshape(h, w)


# ---------------------------------------------------------------------------------------- AGC


def thermal_sequence(rng: np.random.Generator, n: int, shape: tuple[int, int]) -> list[np.ndarray]:
    """Drifting background, noise and a moving hot spot: limits change from frame to frame."""
    yy, xx = np.mgrid[: shape[0], : shape[1]]
    frames = []
    for i in range(n):
        base = 20000 + 300 * i + 40 * xx / shape[1] * (i % 3 + 1) + rng.normal(0, 25, shape)
        cy, cx = 10 + 3 * i, 15 + 5 * i
        base += 900 * np.exp(-((yy - cy) ** 2 + (xx - cx) ** 2) / 8.0)
        frames.append(np.clip(base, 0, 65535).astype(np.uint16))
    return frames


AGC_CONFIGS = [
    AgcConfig(),
    AgcConfig(low_percent=0.0, high_percent=100.0, smoothing=0.0, min_span=1.0),
    AgcConfig(low_percent=5.0, high_percent=95.0, smoothing=0.37, min_span=2000.0),
    AgcConfig(low_percent=0.3, high_percent=99.9, smoothing=0.999, min_span=0.5),
]


def agc_frames() -> list[np.ndarray]:
    rng = np.random.default_rng(7)
    # Two wide ramps first: with the default config the second frame's smoothed low limit is
    # far enough from its float32 value to change a pixel (float32(v) - float32(lo) matters).
    frames = [np.arange(60000, 62582, dtype=np.uint16)[None], np.arange(60191, 62735, dtype=np.uint16)[None]]
    frames += thermal_sequence(rng, 6, (96, 128))
    frames.insert(3, rng.integers(0, 256, (96, 128), dtype=np.uint8))  # 8-bit: passes, limits kept
    frames.append(rng.integers(0, 65536, (40, 50), dtype=np.uint16))  # full range, another size
    frames.append(np.full((7, 3), 12345, dtype=np.uint16))  # flat: min_span decides
    frames.append(np.array([[0, 65535]], dtype=np.uint16))
    # Ramps (spans 50, 56, 126 at 0/100 %, no smoothing) whose stretch lands on x.5 where float32
    # and float64 arithmetic, or a float64 product rounded to float32, round differently.
    for top in (20050, 20056, 20126):
        frames.append(np.tile(np.arange(20000, top + 1, dtype=np.uint16), (3, 1)))
    return frames


@pytest.mark.parametrize("config", AGC_CONFIGS, ids=range(len(AGC_CONFIGS)))
def test_agc_sequence_is_bit_exact(tools: dict[str, Path], tmp_path: Path, config: AgcConfig) -> None:
    frames = agc_frames()
    inputs = [write_pgm(tmp_path / f"in{i}.pgm", f) for i, f in enumerate(frames)]
    opts = ["--low", repr(config.low_percent), "--high", repr(config.high_percent),
            "--smoothing", repr(config.smoothing), "--min-span", repr(config.min_span)]
    agc = PercentileAgc(config)
    expected = []
    for f in frames:
        out = agc(f)
        expected.append((out, None if f.dtype == np.uint8 else agc.limits))
    for flavour in ("asan", "release"):
        outdir = tmp_path / flavour
        outdir.mkdir()
        lines = run(tools[flavour], "agc", *opts, *inputs, outdir).splitlines()
        assert len(lines) == len(frames)
        for i, (line, (want, limits)) in enumerate(zip(lines, expected)):
            got = read_pgm(outdir / f"{i:04d}.pgm")
            assert np.array_equal(got, want), f"{flavour} frame {i}: {np.count_nonzero(got != want)} pixels differ"
            if limits is None:
                assert line == "8bit"
            else:
                assert tuple(float(v) for v in line.split()) == limits  # exact doubles
    # The data is not trivial: the stretch uses the whole output range somewhere.
    assert any(o.min() == 0 and o.max() == 255 for o, _ in expected)


def test_agc_data_tells_float32_from_float64() -> None:
    """The AGC test data is sensitive to each float32 step: stretches done in float64, or with
    float32(v - lo) instead of float32(v) - float32(lo), change pixels, so C code doing that
    would fail above."""
    half = np.float32(0.5)
    variants = {
        "float64": lambda f, lo, span: np.floor((f - lo) * (255.0 / span) + 0.5),
        "float64 product": lambda f, lo, span: np.floor(((f - lo) * (255.0 / span)).astype(np.float32) + half),
        "float32(v - lo)": lambda f, lo, span: np.floor((f - lo).astype(np.float32) * np.float32(255.0 / span) + half),
    }
    differs = dict.fromkeys(variants, 0)
    for config in AGC_CONFIGS:
        agc = PercentileAgc(config)
        for f in agc_frames():
            out = agc(f)
            if f.dtype == np.uint16:
                lo, hi = agc.limits
                span = max(hi - lo, config.min_span)
                for name, variant in variants.items():
                    other = np.clip(variant(f.astype(np.float64), lo, span), 0, 255).astype(np.uint8)
                    differs[name] += int(np.count_nonzero(other != out))
    assert all(differs.values()), differs


# -------------------------------------------------------------------------------------- crops


def run_crops(tool: Path, tmp_path: Path, frame: np.ndarray, cases: list[tuple[list[float], float, int]],
              name: str = "crops", resize: str = "exact",
              floor: float = 0.0) -> list[tuple[np.ndarray, tuple[int, int, int], float] | int]:
    """C crops for (box, factor, size) cases: (crop, (x1, y1, side), resize_factor) or the error code."""
    image = write_pgm(tmp_path / f"{name}.pgm", frame)
    boxes = tmp_path / f"{name}.txt"
    boxes.write_text("".join(f"{' '.join(repr(float(v)) for v in box)} {factor!r} {size} {floor!r}\n"
                             for box, factor, size in cases))
    raw_path = tmp_path / f"{name}.raw"
    lines = run(tool, "crop", "--resize", resize, image, boxes, raw_path).splitlines()
    raw = raw_path.read_bytes()
    assert len(lines) == len(cases)
    results, at = [], 0
    for line, (_, _, size) in zip(lines, cases):
        fields = line.split()
        if fields[0] == "error":
            results.append(int(fields[1]))
            continue
        crop = np.frombuffer(raw, dtype=np.uint8, count=size * size, offset=at).reshape(size, size)
        at += size * size
        results.append((crop, (int(fields[0]), int(fields[1]), int(fields[2])), float(fields[3])))
    assert at == len(raw)
    return results


def check_crops(tool: Path, tmp_path: Path, frame: np.ndarray, cases: list[tuple[list[float], float, int]],
                name: str = "crops", resize: str = "exact", floor: float = 0.0) -> int:
    """Every case equal to sample_target (or both refusing); returns how many crops were compared."""
    compared = 0
    for (box, factor, size), got in zip(cases, run_crops(tool, tmp_path, frame, cases, name, resize, floor)):
        try:
            want, want_factor = sample_target(frame, box, factor, size, resize, floor)
        except (CropError, ValueError, OverflowError):
            assert got == -1, f"{box} x{factor}: the reference refuses, C gave a crop"
            continue
        assert not isinstance(got, int), f"{box} x{factor}: C refused ({got})"
        crop, _, resize_factor = got
        assert np.array_equal(crop, want), (
            f"frame {frame.shape} box {box} x{factor} -> {size}: {np.count_nonzero(crop != want)} pixels differ")
        assert resize_factor == want_factor
        compared += 1
    return compared


RESIZE_MODES = ["exact", "official"]


@pytest.mark.parametrize("resize", RESIZE_MODES)
def test_resize_every_side_to_128_and_256(tools: dict[str, Path], tmp_path: Path, resize: str) -> None:
    """Square sides 1..700 resized to 128 and 256 from inside the frame: the pure resize
    (including 2:1, which cv2 INTER_LINEAR computes as INTER_AREA, and 1:1)."""
    rng = np.random.default_rng(1)
    frame = rng.integers(0, 256, (712, 712), dtype=np.uint8)
    cases = [([3.0, 4.0, float(s), float(s)], 1.0, out) for out in (128, 256) for s in range(1, 701)]
    assert check_crops(tools["asan"], tmp_path, frame, cases, resize=resize) == len(cases)
    # The optimised build computes the same bytes.
    same = run_crops(tools["release"], tmp_path, frame, cases[::7], "release", resize)
    asan = run_crops(tools["asan"], tmp_path, frame, cases[::7], "asan", resize)
    assert all(np.array_equal(a[0], b[0]) for a, b in zip(same, asan))


def random_cases(rng: np.random.Generator, height: int, width: int, n: int) -> list[tuple[list[float], float, int]]:
    cases = []
    for _ in range(n):
        factor, size = [(2.0, 128), (6.0, 256), (7.0, 256), (8.0, 256)][rng.integers(4)]
        if rng.random() < 0.15:  # any factor / output size
            factor, size = float(rng.uniform(0.3, 9.0)), int(rng.integers(1, 300))
        kind = rng.random()
        if kind < 0.2:  # tiny boxes
            w, h = rng.uniform(0.01, 3.0, 2)
        elif kind < 0.4:  # large boxes: crops several times the frame
            w, h = rng.uniform(0.5, 2.0, 2) * (width, height)
        else:
            w, h = rng.uniform(1.0, 40.0, 2)
        spread = 1.5 if rng.random() < 0.25 else 0.0  # mostly overlapping, a quarter far outside
        x = rng.uniform(-spread * width - w, (1 + spread) * width)
        y = rng.uniform(-spread * height - h, (1 + spread) * height)
        if rng.random() < 0.3:  # integer and half-integer corners hit the rounding and edges
            x, y = np.round(2 * x) / 2, np.round(2 * y) / 2
        cases.append(([float(x), float(y), float(w), float(h)], factor, size))
    return cases


@pytest.mark.parametrize("resize", RESIZE_MODES)
@pytest.mark.parametrize("shape", [(512, 640), (97, 131), (33, 20), (5, 7), (2, 2), (1, 1), (1, 40), (40, 1)])
def test_crop_random_boxes(tools: dict[str, Path], tmp_path: Path, shape: tuple[int, int], resize: str) -> None:
    rng = np.random.default_rng(shape[0] * 1000 + shape[1])
    frame = rng.integers(0, 256, shape, dtype=np.uint8)
    n = 160 if shape == (512, 640) else 60
    assert check_crops(tools["asan"], tmp_path, frame, random_cases(rng, *shape, n), resize=resize) == n


@pytest.mark.parametrize("floor", [2.5, 6.0, 10.0])
def test_crop_random_boxes_with_a_search_floor(tools: dict[str, Path], tmp_path: Path, floor: float) -> None:
    """input.search.floor: boxes below the floor are cut at the floor's size, in C as in Python
    (and the floor changes those crops: a tiny box's window is the floor's, not its own)."""
    rng = np.random.default_rng(int(floor * 10))
    frame = rng.integers(0, 256, (512, 640), dtype=np.uint8)
    cases = random_cases(rng, 512, 640, 120)
    assert check_crops(tools["asan"], tmp_path, frame, cases, floor=floor) == 120
    plain = run_crops(tools["asan"], tmp_path, frame, cases, "plain")
    floored = run_crops(tools["asan"], tmp_path, frame, cases, "floored", floor=floor)
    below = [math.sqrt(box[2] * box[3]) < floor for box, _, _ in cases]
    assert all(plain[k][1][2] <= floored[k][1][2] if below[k] else plain[k][1] == floored[k][1]
               for k in range(len(cases)))
    assert sum(plain[k][1][2] < floored[k][1][2] for k in range(len(cases)) if below[k]) >= 5


def edge_cases(height: int, width: int) -> list[tuple[list[float], float, int]]:
    """Crops ending exactly at, one before and one past the right/bottom edge, starting at 0 and
    -1, missing the frame on each side, covering it hugely, and 1-pixel sides."""
    cases = []
    for side in (1, 2, 3, 5, 16):
        for x1 in (-side - 1, -side, -side + 1, -1, 0, 1, width - side - 1, width - side, width - side + 1,
                   width - 1, width, width + 1):
            for y1 in (-side, -1, 0, height - side, height - side + 1, height):
                cases.append(([float(x1), float(y1), float(side), float(side)], 1.0, 16))
    for factor in (3.0, 6.0, 8.0, 25.0):  # side several times the frame
        cases.append(([0.0, 0.0, float(width), float(height)], factor, 256))
        cases.append(([width / 2, height / 2, 1.0, 1.0], factor * 40, 128))
    return cases


@pytest.mark.parametrize("resize", RESIZE_MODES)
@pytest.mark.parametrize("shape", [(48, 64), (1, 9), (9, 1), (1, 1), (2, 3)])
def test_crop_edges_and_huge_crops(tools: dict[str, Path], tmp_path: Path, shape: tuple[int, int], resize: str) -> None:
    frame = np.random.default_rng(3).integers(1, 256, shape, dtype=np.uint8)  # no zero pixels
    cases = edge_cases(*shape)
    assert check_crops(tools["asan"], tmp_path, frame, cases, resize=resize) == len(cases)


def test_one_pixel_wide_frames_crop_to_zeros(tools: dict[str, Path], tmp_path: Path) -> None:
    """The reference's extra right/bottom pad always removes the only column of a 1-wide frame,
    so every crop of it is black; the C side agrees (also checked against the reference above)."""
    frame = np.full((30, 1), 200, dtype=np.uint8)
    cases = [([0.0, 10.0, 1.0, 4.0], 2.0, 128), ([-3.0, 0.0, 7.0, 30.0], 8.0, 256)]
    results = run_crops(tools["asan"], tmp_path, frame, cases)
    for crop, _, _ in results:
        assert not crop.any()


def test_crop_refuses_boxes_too_small_to_crop(tools: dict[str, Path], tmp_path: Path) -> None:
    frame = np.zeros((20, 20), dtype=np.uint8)
    bad = [[5.0, 5.0, 0.0, 3.0], [5.0, 5.0, 3.0, 0.0], [5.0, 5.0, -2.0, 3.0], [5.0, 5.0, 1e-200, 1e-200],
           [5.0, 5.0, float("nan"), 3.0], [5.0, 5.0, float("inf"), 3.0]]
    cases = [(b, 2.0, 128) for b in bad] + [([5.0, 5.0, 3.0, 3.0], 0.0, 128), ([5.0, 5.0, 3.0, 3.0], -1.0, 128)]
    assert run_crops(tools["asan"], tmp_path, frame, cases) == [-1] * len(cases)
    for box, factor, size in cases:  # the reference refuses all of them too
        with pytest.raises((CropError, ValueError, OverflowError)):
            sample_target(frame, box, factor, size)
    # The smallest box that still crops: side 1, one pixel blown up.
    (crop, window, resize_factor), = run_crops(tools["asan"], tmp_path, frame + 9, [([4.0, 4.0, 1e-9, 1e-9], 2.0, 128)])
    assert window == (4, 4, 1) and resize_factor == 128.0 and np.all(crop == 9)


def test_crop_data_tells_linear_exact_from_linear() -> None:
    """The crop data is sensitive to the resize variant: plain INTER_LINEAR differs from the
    reference's INTER_LINEAR_EXACT on it, so a resize that is merely close would fail above."""
    frame = np.random.default_rng(1).integers(0, 256, (712, 712), dtype=np.uint8)
    region = frame[4:4 + 300, 3:3 + 300]
    exact = cv2.resize(region, (256, 256), interpolation=cv2.INTER_LINEAR_EXACT)
    assert np.array_equal(sample_target(frame, [3.0, 4.0, 300.0, 300.0], 1.0, 256)[0], exact)
    official = cv2.resize(region, (256, 256))  # the official sample_target's call: INTER_LINEAR
    assert np.array_equal(sample_target(frame, [3.0, 4.0, 300.0, 300.0], 1.0, 256, "official")[0], official)
    assert not np.array_equal(official, exact)


def test_crop_data_tells_clamped_rows_from_unclamped() -> None:
    """cv2's INTER_LINEAR keeps the unclamped weights for rows above the first / below the last
    source row (the C code models this); the crops above are upscaled too, where clamping them
    like columns changes pixels, so a C that clamped rows would fail the official cases."""
    frame = np.random.default_rng(1).integers(0, 256, (712, 712), dtype=np.uint8)
    region = frame[4:4 + 30, 3:3 + 30]
    up = cv2.resize(region, (256, 256))
    # Clamped rows give the first rows exactly the (rounded) first horizontally resized row.
    first_row = cv2.resize(region[:1], (256, 1))[0]
    assert not np.array_equal(up[0], first_row)


def test_sanitizer_check_catches_a_leak(tmp_path: Path) -> None:
    """The stderr check above does catch what ASan/LSan report in this environment."""
    src = tmp_path / "leak.c"
    src.write_text("#include <stdlib.h>\nint main(void) { void *volatile p = malloc(9); p = 0; return p != 0; }\n")
    leak = compile_tool(tmp_path / "leak", SANITIZE, [src])
    proc = subprocess.run([str(leak)], capture_output=True, text=True, env=ENV)
    assert not sanitizer_clean(proc.stderr)


# ------------------------------------------------------------------------------------ decode


def read_f32(path: Path) -> np.ndarray:
    return np.fromfile(path, dtype=np.float32)


@pytest.mark.parametrize("n", [1, 2, 3, 8, 16, 20, 31, 32, 64])
def test_hann_window_is_bit_exact(tools: dict[str, Path], tmp_path: Path, n: int) -> None:
    run(tools["asan"], "hann", n, tmp_path / "w.f32")
    assert np.array_equal(read_f32(tmp_path / "w.f32").reshape(n, n), hann_window(n))


def random_logits(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    logits = rng.normal(0, 4, shape).astype(np.float32)
    flat = logits.reshape(-1)
    special = np.array([0.0, -0.0, 9.21, -9.21, 60.0, -60.0, 100.0, -100.0, 1e-8], dtype=np.float32)
    flat[::17] = rng.choice(special, flat[::17].size)
    return logits


# Measured here (x86-64 with AVX-512, numpy 2.4): numpy's SIMD float32 exp is off by up to 2.3
# ulp, glibc's expf by 0.5, so 7-15 % of scores differ, by up to 4 ulp: max |diff|
# 1.19e-07, max relative 2.5e-07 (these 16 maps and a 200001-point sweep of [-20, 20]).
SCORE_RTOL = 1e-6


@pytest.mark.parametrize("seed", range(16))
def test_score_map_decode_and_map_back(tools: dict[str, Path], tmp_path: Path, seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    grid, clamp = 16, 1e-4
    logits = random_logits(rng, (1, 1, grid, grid))
    mask = rng.uniform(0, 1.5, (1, 1, grid, grid)).astype(np.float32) if seed % 2 else None
    size_map = rng.uniform(0, 1, (1, 2, grid, grid)).astype(np.float32)
    offset_map = rng.uniform(0, 1, (1, 2, grid, grid)).astype(np.float32)
    window = hann_window(grid)
    logits.tofile(tmp_path / "logits.f32")
    size_map.tofile(tmp_path / "size.f32")
    offset_map.tofile(tmp_path / "offset.f32")
    window.tofile(tmp_path / "window.f32")
    with np.errstate(over="ignore"):  # exp(100) overflows to inf: sigmoid 0, as intended
        want = score_map(logits, mask, clamp)[0, 0]
    want.tofile(tmp_path / "want.f32")
    mask_arg = "-"
    if mask is not None:
        mask.tofile(tmp_path / "mask.f32")
        mask_arg = tmp_path / "mask.f32"

    peak = float(run(tools["asan"], "scores", repr(clamp), tmp_path / "logits.f32", mask_arg, tmp_path / "scores.f32"))
    got = read_f32(tmp_path / "scores.f32").reshape(grid, grid)
    np.testing.assert_allclose(got, want, rtol=SCORE_RTOL, atol=0)
    effective = logits[0, 0] * (mask[0, 0] if mask is not None else 1)
    saturated = np.abs(effective) > 20  # the clamp bounds themselves are exact float32 values
    assert saturated.any() and np.array_equal(got[saturated], want[saturated])
    assert got.min() >= np.float32(clamp) and got.max() <= np.float32(1 - clamp)
    assert peak == pytest.approx(float(want.max()), rel=SCORE_RTOL)

    for use_window in (True, False):
        response = want * window if use_window else want
        box_ref = decode_box(response, size_map[0], offset_map[0])
        # The reference's scores in: the identical box. The C scores in: the same maximum cell
        # (cells' offsets differ by far more than 1e-9).
        for scores_file in ("scores.f32", "want.f32"):
            out = run(tools["asan"], "decode", grid, tmp_path / scores_file,
                      tmp_path / "window.f32" if use_window else "-", tmp_path / "size.f32", tmp_path / "offset.f32")
            box_c = [float(v) for v in out.split()]
            if scores_file == "want.f32":
                assert box_c == box_ref
            else:
                np.testing.assert_allclose(box_c, box_ref, rtol=0, atol=1e-9)

        previous = [float(v) for v in rng.uniform(-50, 600, 4)]
        resize_factor = 256 / math.ceil(math.sqrt(abs(previous[2] * previous[3])) * 6.0 + 1)
        mapped = map_box_back(box_ref, previous, 256, resize_factor)
        line = " ".join(repr(v) for v in [*box_ref, *previous]) + f" 256 {resize_factor!r}\n"
        assert [float(v) for v in run(tools["asan"], "mapback", stdin=line).split()] == mapped


def test_decode_takes_the_first_maximum(tools: dict[str, Path], tmp_path: Path) -> None:
    grid = 8
    scores = np.full((grid, grid), 0.25, dtype=np.float32)
    scores[2, 5] = scores[6, 1] = scores[7, 7] = 0.75  # ties: row-major first wins
    sizes = np.arange(2 * grid * grid, dtype=np.float32).reshape(2, grid, grid) / 128
    offsets = np.linspace(0, 1, 2 * grid * grid, dtype=np.float32).reshape(2, grid, grid)
    for name, arr in (("s", scores), ("z", sizes), ("o", offsets)):
        arr.tofile(tmp_path / f"{name}.f32")
    out = run(tools["asan"], "decode", grid, tmp_path / "s.f32", "-", tmp_path / "z.f32", tmp_path / "o.f32")
    assert [float(v) for v in out.split()] == decode_box(scores, sizes, offsets)
    assert decode_box(scores, sizes, offsets)[2] == float(sizes[0, 2, 5])


def test_map_back_and_clip_random(tools: dict[str, Path]) -> None:
    rng = np.random.default_rng(5)
    map_lines, map_want, clip_lines, clip_want = [], [], [], []
    for _ in range(400):
        norm = [float(v) for v in rng.uniform(-0.2, 1.2, 4)]
        prev = [float(v) for v in rng.uniform(-100, 700, 4)]
        search, rf = int(rng.choice([128, 256, 384])), float(rng.uniform(0.05, 20))
        map_lines.append(" ".join(repr(v) for v in [*norm, *prev]) + f" {search} {rf!r}")
        map_want.append(map_box_back(norm, prev, search, rf))
        box = [float(v) for v in rng.uniform(-300, 900, 4)]
        height, width, margin = int(rng.integers(1, 700)), int(rng.integers(1, 700)), int(rng.integers(0, 20))
        # The minimum size: the margin (the official one number) or its own value.
        min_size = margin if rng.random() < 0.3 else int(rng.integers(1, 30))
        if rng.random() < 0.3:  # small boxes, where the minimum decides
            box[2:] = [float(v) for v in rng.uniform(-2, 12, 2)]
        clip_lines.append(" ".join(repr(v) for v in box) + f" {height} {width} {margin} {min_size}")
        clip_want.append(clip_box(box, height, width, margin, min_size))
    for special in ([float("nan"), -0.0, float("inf"), 5.0], [-0.0, float("nan"), 3.0, float("-inf")]):
        clip_lines.append(" ".join(repr(v) for v in special) + " 100 120 10 2")
        clip_want.append(clip_box(special, 100, 120, 10, 2))
    got_map = run(tools["asan"], "mapback", stdin="\n".join(map_lines) + "\n").splitlines()
    got_clip = run(tools["asan"], "clip", stdin="\n".join(clip_lines) + "\n").splitlines()
    assert [[float(v) for v in line.split()] for line in got_map] == map_want

    def same(a: list[float], b: list[float]) -> bool:  # exact, NaN equal to NaN, sign of zero kept
        return all((math.isnan(x) and math.isnan(y)) or (x == y and math.copysign(1, x) == math.copysign(1, y))
                   for x, y in zip(a, b))

    for line, want in zip(got_clip, clip_want):
        assert same([float(v) for v in line.split()], [float(v) for v in want]), (line, want)


# Measured (glibc exp vs numpy's float64 exp, 2000 draws of 2..20 logits): 8.5 % differ, by at
# most 6.0e-16 relative.
SOFTMAX_RTOL = 1e-12


def test_softmax_at(tools: dict[str, Path], tmp_path: Path) -> None:
    rng = np.random.default_rng(11)
    for i in range(60):
        count = 2 if i < 40 else int(rng.integers(3, 21))
        logits = (rng.normal(0, 5, count) * (10 if i % 7 == 0 else 1)).astype(np.float32)
        logits.tofile(tmp_path / "p.f32")
        index = 1 if count == 2 else int(rng.integers(count))
        want = float(softmax(logits.astype(np.float64))[index])
        got = float(run(tools["asan"], "softmax", tmp_path / "p.f32", index))
        assert got == pytest.approx(want, rel=SOFTMAX_RTOL, abs=1e-300)

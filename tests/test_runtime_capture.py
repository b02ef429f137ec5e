"""The C runtime's frame sources under ASan+UBSan: live V4L2 capture through the simulated
camera (runtime/sim/fake_v4l2.c, preloaded), the Y4M/PGM file source and the recorder.

Everything goes through runtime/tests/capture_probe.c, which prints one checksum line per
frame; the expected checksums come from the Y4M the test wrote with numpy.
"""

from __future__ import annotations

import os
import re
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
W, H, N = 64, 48, 30


# ---- shared build helpers (other runtime tests can import these) -------------------------


def build_runtime(sanitize: bool = True) -> Path:
    """`make -C runtime tests` (ASan+UBSan when sanitize); returns the build folder."""
    jobs = str(os.cpu_count() or 2)
    proc = subprocess.run(
        ["make", "-C", str(REPO / "runtime"), "tests", f"SANITIZE={int(sanitize)}", "-j", jobs],
        capture_output=True,
        text=True,
    )
    if proc.returncode:
        pytest.fail(f"runtime build failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}")
    return REPO / "build" / ("runtime-asan" if sanitize else "runtime")


def asan_library(program: Path) -> str | None:
    """The ASan runtime a program links, which must come first in LD_PRELOAD."""
    out = subprocess.run(["ldd", str(program)], capture_output=True, text=True).stdout
    match = re.search(r"(\S*libasan\.so\S*) => (\S+)", out)
    return match.group(2) if match else None


def sanitizer_env() -> dict[str, str]:
    return {
        "ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0:halt_on_error=1:detect_stack_use_after_return=1",
        "UBSAN_OPTIONS": "print_stacktrace=1:halt_on_error=1",
    }


def fake_camera_env(build: Path, program: Path, source: Path, **settings: object) -> dict[str, str]:
    """Environment that preloads the simulated camera; settings become FTEDGE_FAKE_V4L2_<KEY>."""
    preload = [str(build / "libfakev4l2.so")]
    asan = asan_library(program)
    if asan:
        preload.insert(0, asan)
    env = {"LD_PRELOAD": ":".join(preload), "FTEDGE_FAKE_V4L2_SOURCE": str(source)}
    env.update({f"FTEDGE_FAKE_V4L2_{k.upper()}": str(v) for k, v in settings.items()})
    return env


@pytest.fixture(scope="session")
def runtime_asan_build() -> Path:
    return build_runtime(sanitize=True)


# ---- inputs and the probe ----------------------------------------------------------------


def write_y4m(path: Path, frames: np.ndarray, fps: int = 30, colorspace: str | None = None) -> Path:
    """frames: (n, h, w) uint8 (C mono) or uint16 (C mono16, little-endian)."""
    n, h, w = frames.shape
    cs = colorspace or ("mono16" if frames.dtype == np.uint16 else "mono")
    with open(path, "wb") as f:
        f.write(f"YUV4MPEG2 W{w} H{h} F{fps}:1 Ip A1:1 C{cs}\n".encode())
        for frame in frames:
            f.write(b"FRAME\n")
            f.write(frame.astype("<u2" if frames.dtype == np.uint16 else np.uint8).tobytes())
    return path


def make_frames(bits: int, n: int = N, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.integers(0, 1 << bits, (n, H, W), dtype=np.uint16 if bits == 16 else np.uint8)


def checksums(frame: np.ndarray) -> tuple[int, int]:
    v = frame.astype(np.uint64).ravel()
    weights = (np.arange(v.size, dtype=np.uint64) % 251) + 1
    return int(v.sum()), int((v * weights).sum())


@dataclass
class Probe:
    rc: int
    stdout: str
    stderr: str
    frames: list[dict[str, int]]
    stats: dict[str, int]
    source: str

    def seqs(self) -> list[int]:
        return [f["seq"] for f in self.frames]


def run_probe(build: Path, *args: str, env: dict[str, str] | None = None, timeout: float = 40) -> Probe:
    program = build / "tests" / "capture_probe"
    full_env = {**os.environ, **sanitizer_env(), **(env or {})}
    proc = subprocess.run([str(program), *args], capture_output=True, text=True, env=full_env, timeout=timeout)
    # Sanitizer reports (leaks included) must never appear, whatever the exit status.
    assert "ERROR: " not in proc.stderr, proc.stderr
    assert "runtime error" not in proc.stderr, proc.stderr
    frames, stats, source = [], {}, ""
    for line in proc.stdout.splitlines():
        if line.startswith("frame "):
            frames.append({k: int(v) for k, v in re.findall(r"(\w+)=(\d+)", line)})
        elif line.startswith("stats "):
            stats = {k: int(v) for k, v in re.findall(r"(\w+)=(\d+)", line)}
        elif line.startswith("source "):
            source = line[len("source ") :]
    return Probe(proc.returncode, proc.stdout, proc.stderr, frames, stats, source)


def camera(build: Path, source: Path, *args: str, timeout: float = 40, **settings: object) -> Probe:
    program = build / "tests" / "capture_probe"
    return run_probe(build, "/dev/video0", *args, env=fake_camera_env(build, program, source, **settings),
                     timeout=timeout)


def assert_pixels(probe: Probe, expected: np.ndarray) -> None:
    """Every frame the probe saw equals expected[seq % len] (sum and position-weighted sum)."""
    assert probe.frames, probe.stdout + probe.stderr
    for f in probe.frames:
        want = checksums(expected[f["seq"] % len(expected)])
        assert (f["sum"], f["wsum"]) == want, f"frame {f['seq']}: got {f['sum']},{f['wsum']} want {want}"
        assert (f["w"], f["h"]) == (expected.shape[2], expected.shape[1])


@pytest.fixture()
def src16(tmp_path: Path) -> tuple[Path, np.ndarray]:
    frames = make_frames(16)
    return write_y4m(tmp_path / "src16.y4m", frames), frames


@pytest.fixture()
def src8(tmp_path: Path) -> tuple[Path, np.ndarray]:
    frames = make_frames(8, seed=1)
    return write_y4m(tmp_path / "src8.y4m", frames), frames


# ---- live capture through the simulated camera -------------------------------------------


@pytest.mark.parametrize(
    "bits, asked, offered, pad, negotiated",
    [
        (16, "Y16", "Y16,GREY", 0, "Y16"),
        (16, "GREY", "Y16,GREY", 0, "GREY"),
        (16, "YUYV", "GREY,YUYV", 0, "YUYV"),
        (16, "auto", "YUYV,GREY,Y16", 6, "Y16"),   # auto prefers Y16 wherever it is listed
        (16, "auto", "YUYV,GREY", 6, "GREY"),
        (8, "Y16", "Y16", 4, "Y16"),               # 8-bit camera data served as Y16 (<< 8)
        (8, "YUYV", "YUYV", 8, "YUYV"),
    ],
)
def test_negotiates_format_and_pixels_match(runtime_asan_build, tmp_path, bits, asked, offered, pad, negotiated):
    frames = make_frames(bits, seed=bits)
    src = write_y4m(tmp_path / "src.y4m", frames)
    p = camera(runtime_asan_build, src, "--format", asked, "--frames", str(N), fps=0, formats=offered,
               stride_pad=pad)
    assert p.rc == 0, p.stderr
    assert p.source == f"{negotiated} {W}x{H} @30"
    assert p.seqs() == list(range(N))
    wide = frames.astype(np.uint32) if bits == 16 else frames.astype(np.uint32) << 8
    expected = wide if negotiated == "Y16" else wide >> 8
    assert {f["bits"] for f in p.frames} == {16 if negotiated == "Y16" else 8}
    assert_pixels(p, expected)
    assert all(f["ts_ok"] == 1 for f in p.frames)
    assert p.stats["frames"] == N and p.stats["superseded"] == 0 and p.stats["gaps"] == 0


def test_unsupported_format_lists_offers(runtime_asan_build, src16):
    p = camera(runtime_asan_build, src16[0], "--format", "Y16", fps=0, formats="GREY,YUYV")
    assert p.rc != 0 and not p.frames
    assert f"/dev/video0 does not offer Y16 {W}x{H}; it offers: GREY {W}x{H}, YUYV {W}x{H}" in p.stderr


def test_unsupported_size_lists_offers(runtime_asan_build, src16):
    p = camera(runtime_asan_build, src16[0], "--size", "640x512", fps=0)
    assert p.rc != 0 and not p.frames
    assert f"does not offer Y16 640x512; it offers: Y16 {W}x{H}, GREY {W}x{H}" in p.stderr


def test_other_rate_warns_but_runs(runtime_asan_build, src16):
    p = camera(runtime_asan_build, src16[0], "--fps", "15", "--frames", "3", fps=0)
    assert p.rc == 0, p.stderr
    assert "runs at 30 fps, not the requested 15 (it offers: 30)" in p.stderr
    assert len(p.frames) == 3


def test_error_flagged_frames_are_dropped(runtime_asan_build, src16):
    src, frames = src16
    p = camera(runtime_asan_build, src, "--frames", str(N), fps=0, faults="errflag@3,errflag@7")
    assert p.rc == 0, p.stderr
    assert p.seqs() == [k for k in range(N) if k not in (3, 7)]
    assert p.stats["error_flagged"] == 2 and p.stats["gaps"] == 0
    assert_pixels(p, frames)


def test_eio_restarts_the_stream(runtime_asan_build, src16):
    src, frames = src16
    p = camera(runtime_asan_build, src, "--frames", str(N), fps=0, faults="eio@10")
    assert p.rc == 0, p.stderr
    assert p.stats["restarts"] == 1 and p.stats["reopens"] == 0
    assert "recovering" in p.stdout
    assert p.seqs() == [k for k in range(N) if k != 10]  # frame 10 died with the queue error
    assert_pixels(p, frames)


def test_unplug_reopens_and_streams_on(runtime_asan_build, src16, tmp_path):
    src, frames = src16
    log = tmp_path / "v4l2.log"
    p = camera(runtime_asan_build, src, "--frames", str(N), "--reopen-min-ms", "40", "--reopen-max-ms", "160",
               fps=0, faults="unplug@10:300", log=log)
    assert p.rc == 0, p.stderr
    assert p.stats["reopens"] == 1
    assert p.seqs() == list(range(N))  # it comes back at frame 10
    assert_pixels(p, frames)
    text = log.read_text()
    assert "open -> ENOENT" in text  # tried while gone, backed off, tried again
    assert text.count("open -> ENOENT") <= 8
    # the dead descriptor was released: its buffers unmapped and closed
    assert re.search(r"close \d+ \(unplugged\)", text)


def test_device_returning_with_another_format_is_fatal(runtime_asan_build, src16):
    p = camera(runtime_asan_build, src16[0], "--frames", str(N), "--reopen-min-ms", "20", fps=0,
               faults="unplug@5:100", replug_formats="GREY")
    assert p.rc == 1
    assert p.seqs() == list(range(5))
    assert f"/dev/video0 came back without Y16 {W}x{H}; it now offers: GREY {W}x{H}" in p.stderr


def test_stall_counts_timeouts(runtime_asan_build, src16):
    src, frames = src16
    p = camera(runtime_asan_build, src, "--frames", str(N), "--timeout-ms", "150", fps=0, faults="stall@5:700")
    assert p.rc == 0, p.stderr
    assert p.stats["timeouts"] >= 3
    assert p.seqs() == list(range(N))
    assert_pixels(p, frames)


def test_slow_consumer_gets_the_newest_frame(runtime_asan_build, src16, tmp_path):
    src, frames = src16
    log = tmp_path / "v4l2.log"
    p = camera(runtime_asan_build, src, "--frames", str(N), "--sleep-ms", "200", log=log)  # 30 fps
    assert p.rc == 0, p.stderr
    seqs = p.seqs()
    assert seqs[-1] == N - 1  # the last frame is seen
    assert all(b > a for a, b in zip(seqs, seqs[1:]))
    assert max(b - a for a, b in zip(seqs, seqs[1:])) >= 4  # jumps forward
    assert len(seqs) < N // 2
    assert p.stats["superseded"] > 0 and p.stats["gaps"] > 0
    # every frame between the first and last one seen is returned, superseded or a gap
    accounted = p.stats["frames"] + p.stats["superseded"] + p.stats["gaps"]
    assert seqs[-1] - seqs[0] + 1 <= accounted <= N
    assert_pixels(p, frames)
    assert all(f["ts_ok"] == 1 for f in p.frames)
    check_buffer_protocol(log.read_text(), nbuf=4)


def check_buffer_protocol(log: str, nbuf: int) -> None:
    """Dequeued buffers go back before they are dequeued again; close tears down in order."""
    owned: set[int] = set()
    drains = 0
    for line in log.splitlines():
        if line == "ioctl DQBUF -> EAGAIN":  # end of a drain: only the newest frame is kept
            drains += 1
            assert len(owned) <= 1, f"buffers {sorted(owned)} kept after a drain"
        m = re.match(r"ioctl (QBUF|DQBUF) index=(\d+) .*-> 0", line)
        if m:
            idx = int(m.group(2))
            if m.group(1) == "DQBUF":
                assert idx not in owned, f"buffer {idx} dequeued twice"
                owned.add(idx)
            else:
                owned.discard(idx)
        elif "ioctl STREAMOFF -> 0" in line:
            owned.clear()
        assert len(owned) <= nbuf
    assert drains > 0
    tail = [line for line in log.splitlines() if not line.startswith("ioctl DQBUF -> EAGAIN")][-(nbuf + 3):]
    assert tail[0] == "ioctl STREAMOFF -> 0"
    assert sorted(tail[1 : nbuf + 1]) == [f"munmap index={i}" for i in range(nbuf)]
    assert tail[nbuf + 1] == "ioctl REQBUFS count=0 -> 0"
    assert tail[nbuf + 2].startswith("close ")


def test_timestamps_ahead_of_the_clock_are_clamped(runtime_asan_build, src16):
    src, frames = src16
    p = camera(runtime_asan_build, src, "--frames", "10", fps=0, faults="ahead@2:300000,ahead@5:8000000")
    assert p.rc == 0, p.stderr
    assert p.seqs() == list(range(10))
    assert all(f["ts_ok"] == 1 for f in p.frames)


def test_loop_at_end_keeps_counting(runtime_asan_build, src8):
    src, frames = src8
    p = camera(runtime_asan_build, src, "--format", "GREY", "--frames", str(N + 12), fps=0, at_end="loop")
    assert p.rc == 0, p.stderr
    assert p.seqs() == list(range(N + 12))
    assert_pixels(p, frames)


# ---- file sources and the recorder -------------------------------------------------------


@pytest.mark.parametrize("bits", [8, 16])
def test_y4m_file_reads_back_exactly(runtime_asan_build, tmp_path, bits):
    frames = make_frames(bits, n=5, seed=bits + 3)
    src = write_y4m(tmp_path / "clip.y4m", frames, fps=25)
    p = run_probe(runtime_asan_build, str(src), "--frames", "100")
    assert p.rc == 0, p.stderr
    assert p.source == "file fps=25"
    assert p.seqs() == list(range(5))
    assert {f["bits"] for f in p.frames} == {bits}
    assert_pixels(p, frames)


def test_y4m_420_takes_the_luma_plane(runtime_asan_build, tmp_path):
    frames = make_frames(8, n=3, seed=9)
    path = tmp_path / "c420.y4m"
    chroma = np.full(2 * (W // 2) * (H // 2), 77, np.uint8).tobytes()
    with open(path, "wb") as f:
        f.write(f"YUV4MPEG2 W{W} H{H} F30000:1001 It A0:0 C420jpeg XYSCSS=420JPEG\n".encode())
        for frame in frames:
            f.write(b"FRAME Ixyz\n" + frame.tobytes() + chroma)
    p = run_probe(runtime_asan_build, str(path))
    assert p.rc == 0, p.stderr
    assert p.seqs() == [0, 1, 2]
    assert_pixels(p, frames)


@pytest.mark.parametrize("bits", [8, 16])
def test_pgm_folder_reads_back_exactly(runtime_asan_build, tmp_path, bits):
    frames = make_frames(bits, n=4, seed=bits + 5)
    folder = tmp_path / "pgm"
    folder.mkdir()
    maxval = 255 if bits == 8 else 65535
    for i in reversed(range(len(frames))):  # written out of order: read back in name order
        body = frames[i].astype(">u2" if bits == 16 else np.uint8).tobytes()
        (folder / f"f{i:04d}.pgm").write_bytes(f"P5\n# frame {i}\n{W} {H}\n{maxval}\n".encode() + body)
    (folder / "notes.txt").write_text("ignored")
    p = run_probe(runtime_asan_build, str(folder))
    assert p.rc == 0, p.stderr
    assert p.seqs() == list(range(4))
    assert {f["bits"] for f in p.frames} == {bits}
    assert_pixels(p, frames)


def test_pgm_folder_size_mismatch_names_the_file(runtime_asan_build, tmp_path):
    folder = tmp_path / "pgm"
    folder.mkdir()
    (folder / "a.pgm").write_bytes(f"P5 {W} {H} 255\n".encode() + bytes(W * H))
    (folder / "b.pgm").write_bytes(b"P5 8 8 255\n" + bytes(64))
    p = run_probe(runtime_asan_build, str(folder))
    assert p.rc == 1 and len(p.frames) == 1
    assert "b.pgm is 8x8 8-bit but" in p.stderr and "all PGM frames must match" in p.stderr


def test_truncated_y4m_is_a_clear_error(runtime_asan_build, tmp_path):
    frames = make_frames(16, n=4, seed=4)
    path = write_y4m(tmp_path / "cut.y4m", frames)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) - W * H])  # half of frame 3 (16-bit) is missing
    p = run_probe(runtime_asan_build, str(path))
    assert p.rc == 1
    assert p.seqs() == [0, 1, 2]
    assert f"{path}: frame 3 is truncated ({W * H} of {W * H * 2} bytes)" in p.stderr


@pytest.mark.parametrize("fmt", ["Y16", "GREY"])
def test_recorder_round_trip(runtime_asan_build, src16, tmp_path, fmt):
    src, frames = src16
    out = tmp_path / "rec.y4m"
    live = camera(runtime_asan_build, src, "--format", fmt, "--frames", "12", "--record", str(out), fps=0,
                  stride_pad=2)
    assert live.rc == 0, live.stderr
    assert out.exists() and not Path(str(out) + ".part").exists()
    header = out.read_bytes().split(b"\n", 1)[0].decode()
    assert header == f"YUV4MPEG2 W{W} H{H} F30:1 Ip A1:1 C{'mono16' if fmt == 'Y16' else 'mono'}"
    back = run_probe(runtime_asan_build, str(out), "--frames", "100")
    assert back.rc == 0, back.stderr
    strip = lambda p: [(f["bits"], f["sum"], f["wsum"]) for f in p.frames]  # noqa: E731
    assert strip(back) == strip(live) and len(back.frames) == 12


def test_recorder_failure_leaves_no_part_file(runtime_asan_build, src16, tmp_path):
    out = tmp_path / "missing-dir" / "rec.y4m"
    p = camera(runtime_asan_build, src16[0], "--frames", "3", "--record", str(out), fps=0)
    assert p.rc == 1
    assert f"cannot create {out}.part" in p.stderr


def test_probe_runs_under_sanitizers(runtime_asan_build):
    # Guards the "no ERROR: in stderr" checks above from passing vacuously.
    assert asan_library(runtime_asan_build / "tests" / "capture_probe")


@pytest.mark.parametrize(
    "kind, message",
    [
        ("/dev/null", "/dev/null is not a V4L2 device; pass a /dev/videoN capture node"),
        ("/dev/video-ftedge-missing", "cannot open /dev/video-ftedge-missing: No such file or directory"),
        ("text", "is neither a Y4M file nor a folder of .pgm files"),
        ("empty-dir", "holds no .pgm files"),
    ],
)
def test_open_errors_are_one_clear_line(runtime_asan_build, tmp_path, kind, message):
    target = kind
    if kind == "text":
        target = str(tmp_path / "clip.mp4")
        Path(target).write_text("not a video")
    elif kind == "empty-dir":
        target = str(tmp_path)
    p = run_probe(runtime_asan_build, target)
    assert p.rc == 2 and not p.frames
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], p.stderr

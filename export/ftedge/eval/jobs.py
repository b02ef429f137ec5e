"""Tracking runs over sequences in N processes (`--jobs N` of ftedge-track, ftedge-ablation and
ftedge-int8-accuracy): one task per (run, sequence), spread over a spawn process pool.

A Sequence holds closures (its frame reader), which do not pickle, so a task names the sequence
by how the command loaded it (SequenceSource: --data / --split / --limit / --frames, plus the
replica's sensor noise) and each worker loads it again. Each worker builds the run's back-end
once and a fresh tracker per sequence, exactly as one process would (ReferenceTracker.initialize
resets every per-sequence state), and writes the sequence's result files itself; --jobs 1 runs the
same tasks in this process. The threads are split: each job's graphs run with --threads / N
(at least 1), so the machine is not oversubscribed; results are the same as --jobs 1 with that
many threads (tests/test_user_frictions.py checks the files are identical).
"""

from __future__ import annotations

import multiprocessing
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ftedge.datasets import Sequence, first_frames, load_sequences, with_sensor_noise
from ftedge.progress import Progress, bar as progress_bar
from ftedge.tracker.core import FrameResult, ReferenceTracker, TrackerConfig
from ftedge.tracker.redetect import RedetectConfig


@dataclass(frozen=True)
class SequenceSource:
    """The sequences as a command loaded them, by name: load() gives them again in any process."""

    data: Path | None = None
    split: str | None = None
    limit: int | None = None
    frames: int | None = None

    def load(self) -> list[Sequence]:
        return [first_frames(s, self.frames) for s in load_sequences(self.data, self.split, self.limit)]


@dataclass(frozen=True)
class TrackRun:
    """One tracking run: every sequence of the source, with these settings, into `out`."""

    model: Path
    out: Path
    backend: str = "onnx"
    precision: str = "fp32"
    atm: bool = True
    fixed_factor: float | None = None
    threads: int = 2
    settings: dict[str, Any] = field(default_factory=dict)  # TrackerConfig overrides
    redetect: dict[str, Any] = field(default_factory=dict)  # RedetectConfig overrides
    replica: int = 0  # > 0: seeded sensor noise of `sigma` counts (ftedge.studies.paired)
    sigma: float = 0.0

    def engine_key(self) -> tuple[Any, ...]:
        return (str(self.model), self.backend, self.precision, self.threads)


# Per process: the loaded sequences and back-ends (a worker serves many tasks).
_SEQUENCES: dict[SequenceSource, list[Sequence]] = {}
_ENGINES: dict[tuple[Any, ...], Any] = {}


def _sequences(source: SequenceSource) -> list[Sequence]:
    if source not in _SEQUENCES:
        _SEQUENCES[source] = source.load()
    return _SEQUENCES[source]


def _engine(run: TrackRun) -> Any:
    from ftedge.tracker.backends import make_backend

    key = run.engine_key()
    if key not in _ENGINES:
        _ENGINES[key] = make_backend(run.backend, run.model, run.precision, run.threads)
    return _ENGINES[key]


def track_one(run: TrackRun, source: SequenceSource, index: int,
              bar: Progress | None = None) -> tuple[str, list[FrameResult]]:
    """Sequence `index` of the source tracked as `run` says; its files written into run.out."""
    from ftedge.eval.track import track_sequence, write_results

    seq = _sequences(source)[index]
    if run.replica > 0:
        seq = with_sensor_noise(seq, run.sigma, run.replica)
    engine = _engine(run)
    overrides: dict[str, Any] = {"sra": False, "base_factor": run.fixed_factor} if run.fixed_factor else {}
    overrides.update(run.settings)
    tracker = ReferenceTracker(engine, TrackerConfig.from_manifest(engine.manifest, **overrides),
                               RedetectConfig.from_manifest(engine.manifest, **run.redetect))
    results, times = track_sequence(tracker, seq, run.atm, bar)
    write_results(run.out, seq, results, times)
    return seq.name, results


def _start_worker(threads: int) -> None:
    # Torch (the torch back-end) and OpenCV would otherwise each take every core in every job.
    import cv2
    import torch

    torch.set_num_threads(threads)
    cv2.setNumThreads(1)


def job_threads(threads: int, jobs: int) -> int:
    """Threads per job: --threads split between the jobs, at least 1."""
    return max(1, threads // max(1, jobs))


def track_runs(runs: list[TrackRun], source: SequenceSource, jobs: int = 1,
               desc: str = "track") -> list[dict[str, list[FrameResult]]]:
    """Every run over every sequence of `source`; per run, {sequence name: results} in sequence order."""
    if jobs < 1:
        raise ValueError(f"--jobs {jobs}: give 1 or more processes")
    sequences = _sequences(source)
    for run in runs:
        run.out.mkdir(parents=True, exist_ok=True)
    tasks = [(r, i) for r in range(len(runs)) for i in range(len(sequences))]
    frames = {i: max(0, len(s) - 1) for i, s in enumerate(sequences)}
    done: dict[tuple[int, int], tuple[str, list[FrameResult]]] = {}
    with progress_bar(total=sum(frames[i] for _, i in tasks), desc=f"{desc} ({jobs} jobs)" if jobs > 1 else desc,
                      unit="frame") as bar:
        if jobs == 1:
            for r, i in tasks:
                bar.set_postfix_str(f"{runs[r].out.name} {sequences[i].name}")
                done[r, i] = track_one(runs[r], source, i, bar)  # the bar counts each frame
        else:
            context = multiprocessing.get_context("spawn")  # no fork of a process holding ORT/torch threads
            threads = min(run.threads for run in runs) if runs else 1
            with ProcessPoolExecutor(max_workers=min(jobs, len(tasks)) or 1, mp_context=context,
                                     initializer=_start_worker, initargs=(threads,)) as pool:
                futures = {pool.submit(track_one, runs[r], source, i): (r, i) for r, i in tasks}
                pending = set(futures)
                while pending:
                    # FIRST_COMPLETED, not FIRST_EXCEPTION: the latter returns only once every task
                    # is done when none fails, so the bar sat at 0 % for the whole run.
                    finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                    for future in finished:
                        error = future.exception()
                        if error is not None:
                            for other in pending:
                                other.cancel()
                            raise error
                        r, i = futures[future]
                        done[r, i] = future.result()
                        bar.update(frames[i])
    return [{done[r, i][0]: done[r, i][1] for i in range(len(sequences))} for r in range(len(runs))]

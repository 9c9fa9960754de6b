"""Labelling benchmark: accuracy across subjects, throughput on one core, training time.

Run with `make bench` (all benchmarks) or `python -m bench.labelling`.
"""
from __future__ import annotations

import dataclasses
import tempfile
import time
from pathlib import Path

import c3d
import numpy as np
import torch
from scipy.interpolate import CubicSpline

from autolabel import Labeller, Trial, read_trial, trial_bytes
from autolabel.simulate import evaluate, overall, simulate_capture

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
RUNNING = DATA / "hamner2013-running"
WALKING = DATA / "schreiber2019-walking"
OURS = {}
PAPER = {"grid": (3, 2, 2), "hidden": (64,)}


def running(*subjects: str) -> list[Trial]:
    return [read_trial(p) for s in subjects for p in sorted((RUNNING / s).glob("Run_*.trc"))]


def walking(*subjects: str) -> list[Trial]:
    return [read_trial(p) for s in subjects for p in sorted((WALKING / s).glob("*_C*.c3d"))]


def resampled(trial: Trial, rate: float) -> Trial:
    """The trial at another frame rate (cubic spline in time; the shared running trials have no gaps)."""
    time = np.arange(trial.n_frames) / trial.rate
    points = CubicSpline(time, trial.points, axis=0)(np.arange(0.0, time[-1], 1.0 / rate))
    return dataclasses.replace(trial, points=points, rate=rate)


def accuracy_rows() -> list[tuple]:
    """(data, configuration, condition, correct, wrong, missing) for every cross-subject case."""
    walkers = sorted(p.name for p in WALKING.iterdir() if p.is_dir())
    cases = [
        ("running: train 01-03, label 04+08", running("subject01", "subject02", "subject03"), running("subject04", "subject08")),
        ("walking: train 3 subjects, label 3", walking(*walkers[:3]), walking(*walkers[3:])),
        ("rate: train 100 Hz (01,03,04), label 120 Hz (02)", running("subject01", "subject03", "subject04"), running("subject02")),
        ("rate: train 120 Hz (01,03,04 resampled), label 100 Hz (08)",
         [resampled(t, 120.0) for t in running("subject01", "subject03", "subject04")], running("subject08")),
    ]
    conditions = {"shuffled": {}, "occluded 0.5/s": {"occlusion_rate": 0.5}}
    rows = []
    for name, train, test in cases:
        for config_name, config in (("ours", OURS), ("paper 3x2x2/64", PAPER)):
            if name.startswith("rate") and config is PAPER:
                continue
            model = Labeller(**config).fit(train)
            for condition, options in conditions.items():
                total = overall(evaluate(model, test, heading=None, **options))
                rows.append((name, config_name, condition, total["correct"], total["wrong"], total["missing"]))
                print(f"  {name:<60} {config_name:<15} {condition:<15} {total['correct']:9.3%}", flush=True)
    return rows


def long_capture(frames: int = 30_000) -> tuple[Trial, bytes]:
    """A shuffled capture of at least `frames` frames (subject08's runs, repeated) and its C3D bytes."""
    trials = running("subject08")
    markers = [m for m in trials[0].labels if all(m in t.labels for t in trials)][:40]
    pieces = [simulate_capture(t, markers, seed=i)[0].points for i, t in enumerate(trials)]
    points = np.concatenate(pieces)
    points = np.concatenate([points] * int(np.ceil(frames / len(points))))
    capture = Trial([f"P{i}" for i in range(points.shape[1])], points, 100.0, name="long.c3d")
    return capture, trial_bytes(capture, "c3d")


def throughput(model: Labeller) -> dict:
    capture, data = long_capture()
    torch.set_num_threads(1)
    with tempfile.NamedTemporaryFile(suffix=".c3d") as f:
        f.write(data)
        f.flush()
        start = time.perf_counter()
        with open(f.name, "rb") as handle:
            for _ in c3d.Reader(handle).read_frames():
                pass
        parse = time.perf_counter() - start
        start = time.perf_counter()
        capture = read_trial(f.name)
        ours = time.perf_counter() - start
    model.label(capture)  # warm: compiled loops and first-touch memory are not what is measured
    label = min(_timed(model.label, capture) for _ in range(3))
    torch.set_num_threads(2)
    return {"frames": len(capture.points), "points": capture.points.shape[1], "c3d_parse_s": parse,
            "read_trial_s": ours, "label_s": label, "fps": len(capture.points) / label}


def _timed(function, *args) -> float:
    start = time.perf_counter()
    function(*args)
    return time.perf_counter() - start


def main() -> None:
    torch.set_num_threads(2)
    print("accuracy (simulated captures of unseen subjects, random heading):")
    rows = accuracy_rows()
    train = running("subject01", "subject02", "subject03")
    start = time.perf_counter()
    model = Labeller().fit(train)
    training = time.perf_counter() - start
    speed = throughput(model)
    print()
    print(f"{'case':<60} {'model':<15} {'capture':<15} {'correct':>9} {'wrong':>8} {'missing':>8}")
    for name, config, condition, correct, wrong, missing in rows:
        print(f"{name:<60} {config:<15} {condition:<15} {correct:9.3%} {wrong:8.3%} {missing:8.3%}")
    print()
    print(f"{'measure':<58} {'value':>12} {'target':>10}")
    print(f"{'labelling throughput, 1 core, %d frames x %d points (frames/s)' % (speed['frames'], speed['points']):<58} {speed['fps']:>12,.0f} {'>= 20,000':>10}")
    print(f"{'  labelling time, best of 3 (s)':<58} {speed['label_s']:>12.2f}")
    print(f"{'  c3d package: parse the same file (s)':<58} {speed['c3d_parse_s']:>12.2f}")
    print(f"{'  read_trial: the same file (s)':<58} {speed['read_trial_s']:>12.2f}")
    print(f"{'training time, %d trials, 2 cores (s)' % len(train):<58} {training:>12.1f} {'<= 60':>10}")


if __name__ == "__main__":
    main()

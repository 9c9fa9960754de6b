"""Choosing the network: sensor grid, depth and width, compared across subjects.

For each configuration, train on some subjects and measure on simulated captures of the
others (shuffled, random heading): the median error of the network's estimates, and how often
a single frame paired on its own (optimal assignment, no tracking) gets every label right.
Run with `python -m bench.architecture`.
"""
from __future__ import annotations

import time

import numpy as np
from scipy.optimize import linear_sum_assignment

from autolabel import Labeller
from autolabel.normalise import detect_vertical
from autolabel.simulate import simulate_capture
from bench.labelling import WALKING, running, walking

CONFIGS = {
    "paper: 3x2x2, one layer of 64": {"grid": (3, 2, 2), "hidden": (64,)},
    "3x2x2, 256-256": {"grid": (3, 2, 2), "hidden": (256, 256)},
    "6x4x6, one layer of 256": {"grid": (6, 4, 6), "hidden": (256,)},
    "6x4x6, 256-256 (default)": {},
    "8x6x8, 256-256": {"grid": (8, 6, 8)},
    "6x4x6, 512-512-512": {"hidden": (512, 512, 512)},
}


def measure(model: Labeller, trials) -> tuple[float, float]:
    errors, frames_right = [], []
    for i, trial in enumerate(trials):
        markers = [m for m in model.markers_ if m in trial.labels]
        capture, truth = simulate_capture(trial, markers, heading=None, seed=i)
        estimates, _ = model.estimate(capture.points, detect_vertical(truth))
        estimates = estimates[:, [model.markers_.index(m) for m in markers]]
        errors.append(np.nanmedian(np.linalg.norm(estimates - truth, axis=-1)))
        for f in range(0, len(truth), 5):
            cost = np.linalg.norm(estimates[f][:, None] - truth[f][None], axis=-1)
            rows, cols = linear_sum_assignment(cost)
            frames_right.append(np.mean(rows == cols))
    return float(np.mean(errors)), float(np.mean(frames_right))


def main() -> None:
    walkers = sorted(p.name for p in WALKING.iterdir() if p.is_dir())
    cases = {
        "running": (running("subject01", "subject02", "subject03"), running("subject04", "subject08")),
        "walking": (walking(*walkers[:3]), walking(*walkers[3:])),
    }
    print(f"{'configuration':<30} {'data':<8} {'train s':>8} {'median error mm':>16} {'single-frame pairing':>21}")
    for name, params in CONFIGS.items():
        for data, (train, test) in cases.items():
            start = time.perf_counter()
            model = Labeller(**params).fit(train)
            seconds = time.perf_counter() - start
            error, right = measure(model, test)
            print(f"{name:<30} {data:<8} {seconds:>8.1f} {error:>16.1f} {right:>21.2%}", flush=True)


if __name__ == "__main__":
    main()

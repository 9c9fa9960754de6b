"""Labelling benchmark: accuracy across subjects, throughput on one core, training time.

Run with `make bench` (all benchmarks) or `python -m bench.labelling`; `--accuracy running`
(or walking, opencap, splits, comma-separated; empty for none) chooses the accuracy datasets.
"""
from __future__ import annotations

import argparse
import compileall
import dataclasses
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import NamedTuple

import c3d
import numpy as np
import torch
from scipy.interpolate import CubicSpline

from autolabel import Labeller, Trial, read_trial, trial_bytes
from autolabel.audit import audit, corrected
from autolabel.evaluation import Loso, leave_one_subject_out, read_dataset
from autolabel.simulate import PROFILES, evaluate, overall, simulate_capture

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
RUNNING = DATA / "hamner2013-running"
WALKING = DATA / "schreiber2019-walking"
OPENCAP = DATA / "opencap-lab-activities"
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
    """(data, configuration, condition, correct, wrong, missing) for fixed splits of subjects
    (`--accuracy splits`): these subjects were those the heuristics were tuned on, so their
    figures stand beside the leave-one-subject-out ones, never alone."""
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


HARSH = {"profiles": "harsh"}
AUDITED = "harsh, truth as audited"
NO_REFLECTIONS = {"profiles": tuple(p for p in PROFILES if p != "reflections")}
DATASETS = {
    # name: (folder, trial files, labels left out of the model, capture conditions)
    "running": (RUNNING, ["Run_*.trc"], ["RTH2"], {
        "harsh": HARSH, "harsh without reflections": NO_REFLECTIONS,
        "as recorded, all points": {"as_recorded": True}}),
    "walking": (WALKING, ["*_C*.c3d"], ["L_FME", "R_FME", "L_TAM", "R_TAM"], {
        "harsh": HARSH, "harsh without reflections": NO_REFLECTIONS,
        "as recorded, with medial": {"as_recorded": True}}),
    "opencap": (OPENCAP, ["*.trc"], ["R_HJC", "L_HJC", "R_HJC_reg", "L_HJC_reg"], {"harsh": HARSH}),
}
"""Leave-one-subject-out cases: the model's markers are those every trial of the dataset holds,
less the left-out labels: running, RTH2, which some subjects of the study lack, for the 40 markers
the data's README calls shared (subject04's Run_5 lacks LMT5), so that every trial holds 2 points
or more outside the set; walking, its 4 medial markers, so that the 48-marker model meets them as
recorded; opencap, its computed hip joint centres."""


def loso(name: str) -> tuple[list[str], dict[str, Loso]]:
    """The model's markers and the scores of every condition of the dataset `name`."""
    folder, patterns, left_out, conditions = DATASETS[name]
    groups = read_dataset(folder, patterns)
    trials = [t for group in groups.values() for t in group]
    markers = [m for m in trials[0].labels if m not in left_out and all(m in t.labels for t in trials)]

    def progress(fraction: float, message: str) -> None:
        if "epoch" not in message or "epoch 1/" in message:
            print(f"  {name}: {fraction:4.0%} {message}", flush=True)

    scores = leave_one_subject_out(groups, {"markers": markers}, conditions, progress=progress)
    named = {s: [dataclasses.replace(t, name=f"{s}/{Path(t.name).name}", subject=s) for t in group]
             for s, group in groups.items()}
    findings = audit([t for group in named.values() for t in group])
    if findings:  # the ground truth's own errors, as `autolabel audit` finds them: the figures with them mended
        print(f"  {name}: audit findings in the ground truth, mended for the audited row: " + "; ".join(
            f"{f['trial']} {'/'.join(f['labels'])} frames {f['start']}-{f['stop']}" for f in findings))
        mended = {s: [corrected(t, findings) for t in group] for s, group in named.items()}
        audited = {AUDITED: HARSH} | {f"{c}, truth as audited": o for c, o in conditions.items() if o.get("as_recorded")}
        scores |= leave_one_subject_out(mended, {"markers": markers}, audited, progress=progress)
    return markers, scores


def print_loso(results: dict[str, tuple[list[str], dict[str, Loso]]]) -> None:
    """One row per held-out subject, the worst and all subjects, per dataset and condition; then
    the reflections' cost and the issue's targets."""
    print(f"{'data':<8} {'markers':>7} {'capture':<44} {'held out':<18} {'right':>8} {'wrong':>7} {'missing':>7} "
          f"{'review':>7} {'flagged':>7} {'w<=m':>4} {'extra':>5}")
    for name, (markers, conditions) in results.items():
        for condition, scores in conditions.items():
            named = [(row["subject"], row) for row in scores.rows]
            named += [(f"worst: {scores.worst['subject']}", scores.worst), ("all subjects", scores.total)]
            for held_out, r in named:
                extra = r.get("extra_labelled", "")
                print(f"{name:<8} {len(markers):>7} {condition:<44} {held_out:<18} {r['correct']:>8.3%} {r['wrong']:>7.3%} "
                      f"{r['missing']:>7.3%} {r['review_recall']:>7.1%} {r['flagged']:>7.1%} "
                      f"{'yes' if r['wrong'] <= r['missing'] else 'NO':>4} {extra:>5}")
    print("review: wrong samples inside the report's review ranges; flagged: frames inside them; "
          "w<=m: wrong at most missing; extra: samples of points outside the marker set that carry a label")
    print()
    print(f"{'target (issue 16)':<92} {'value':>9} {'target':>9}")
    for name, (_, conditions) in results.items():
        harsh = conditions["harsh"]
        worst_right, worst_wrong = (">= 99.5 %", "<= 0.1 %") if name == "opencap" else (">= 99.9 %", "<= 0.05 %")
        print(f"{name + ', harsh: worst subject right':<92} {harsh.worst['correct']:>9.3%} {worst_right:>9}")
        print(f"{name + ', harsh: worst subject wrong (most wrong)':<92} "
              f"{max(r['wrong'] for r in harsh.rows):>9.3%} {worst_wrong:>9}")
        if name != "opencap":
            print(f"{name + ', harsh: all subjects right':<92} {harsh.total['correct']:>9.3%} {'>= 99.95 %':>9}")
        print(f"{name + ', harsh: review recall, all subjects':<92} {harsh.total['review_recall']:>9.1%} {'>= 95 %':>9}")
        print(f"{name + ', harsh: frames flagged, most of any subject':<92} "
              f"{max(r['flagged'] for r in harsh.rows):>9.1%} {'<= 5 %':>9}")
        if AUDITED in conditions:
            print(f"{name + ', harsh, truth as audited: worst subject right':<92} "
                  f"{conditions[AUDITED].worst['correct']:>9.3%} {worst_right:>9}")
            print(f"{name + ', harsh, truth as audited: worst subject wrong (most wrong)':<92} "
                  f"{max(r['wrong'] for r in conditions[AUDITED].rows):>9.3%} {worst_wrong:>9}")
        if "harsh without reflections" in conditions:
            without = conditions["harsh without reflections"]
            lost = max(a["correct"] - b["correct"] for a, b in zip(without.rows, harsh.rows))
            print(f"{name + ': right lost to 3 stationary reflections, most of any subject':<92} "
                  f"{100 * lost:>7.3f} pt {'<= 0.1 pt':>9}")
        for recorded in (c for c in conditions if c.startswith("as recorded")):
            scores = conditions[recorded]
            print(f"{name + ', ' + recorded + ': worst subject right':<92} {scores.worst['correct']:>9.3%} {'>= 99.9 %':>9}")
            print(f"{name + ', ' + recorded + ': worst subject wrong (most wrong)':<92} "
                  f"{max(r['wrong'] for r in scores.rows):>9.3%} {'<= 0.05 %':>9}")
            print(f"{name + ', ' + recorded + ': samples of extra points labelled':<92} "
                  f"{scores.total['extra_labelled']:>9} {'0':>9}")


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
    """Speed on one core: the c3d package's parse, `autolabel label` as a whole process and
    labelling in-process (3k, 10k and 30k frames) of the same capture, each the best of 3, and
    `autolabel keys list`."""
    capture, data = long_capture()
    torch.set_num_threads(1)
    _compile_sources()
    with tempfile.TemporaryDirectory() as folder:
        path, model_path = Path(folder) / "long.c3d", Path(folder) / "model.npz"
        path.write_bytes(data)
        model.save(model_path)
        parse = min(_timed(_parse, path) for _ in range(3))
        ours = min(_timed(read_trial, path) for _ in range(3))
        capture = read_trial(path)
        command = ["label", "--model", model_path, path, "--out", Path(folder) / "labelled.c3d"]
        whole = min(_timed(_autolabel, *command) for _ in range(3))
        env = {"AUTOLABEL_DATABASE_URL": f"sqlite:///{Path(folder) / 'keys.db'}"}
        _autolabel("db", "upgrade", env=env)
        keys = min(_timed(_autolabel, "keys", "list", env=env) for _ in range(3))
    model.label(capture)  # warm: compiled loops and first-touch memory are not what is measured
    sweep = {n: min(_timed(model.label, dataclasses.replace(capture, points=capture.points[:n])) for _ in range(3))
             for n in SWEEP}
    torch.set_num_threads(2)
    return {"frames": SWEEP[-1], "points": capture.points.shape[1], "c3d_parse_s": parse, "read_trial_s": ours, "file_frames": len(capture.points),
            "fps": SWEEP[-1] / sweep[SWEEP[-1]].wall, "fps_cpu": SWEEP[-1] / sweep[SWEEP[-1]].cpu,
            "process_s": whole, "keys_list_s": keys, "sweep": sweep}


SWEEP = (3_000, 10_000, 30_000)  # capture lengths (frames) of the in-process sweep; lab trials have 1-3k


def _compile_sources() -> None:
    """Bytecode for the project's packages, as the image has it (Dockerfile) and pip writes for an
    installed package: where PYTHONDONTWRITEBYTECODE is set (the image, and this project's machines)
    no process writes it, and each would compile the sources anew (0.05 s of `autolabel label`)."""
    for package in ("autolabel", "service", "worker", "console"):
        compileall.compile_dir(Path(__file__).resolve().parents[1] / package, quiet=1)


def _parse(path: Path) -> None:
    with open(path, "rb") as handle:
        for _ in c3d.Reader(handle).read_frames():
            pass


def _autolabel(*args, env: dict | None = None) -> None:
    """Run the console script as a user does, in a process of its own."""
    command = [sys.executable, "-m", "console", *map(str, args)]
    subprocess.run(command, check=True, capture_output=True, env={**os.environ, **(env or {})})


class Timing(NamedTuple):
    """Seconds of one run: wall clock, and CPU of this process and of the children it waited for
    (on a machine shared with other work the CPU time varies less)."""

    wall: float
    cpu: float


def _timed(function, *args, **kwargs) -> Timing:
    def cpu() -> float:
        children = resource.getrusage(resource.RUSAGE_CHILDREN)
        return time.process_time() + children.ru_utime + children.ru_stime

    start, start_cpu = time.perf_counter(), cpu()
    function(*args, **kwargs)
    return Timing(time.perf_counter() - start, cpu() - start_cpu)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m bench.labelling", description=__doc__)
    parser.add_argument("--accuracy", default="running,walking,opencap",
                        help="accuracy datasets, comma-separated: running, walking, opencap (leave one subject "
                             "out), splits (fixed splits of subjects); empty for none")
    chosen = [name.strip() for name in parser.parse_args(argv).accuracy.split(",") if name.strip()]
    unknown = set(chosen) - {*DATASETS, "splits"}
    if unknown:
        parser.error(f"unknown accuracy datasets {sorted(unknown)}")
    if [name for name in chosen if name in DATASETS]:
        # One thread per training: two threads on two cores shared with anything else spin.
        torch.set_num_threads(1)
        start, cpu = time.perf_counter(), time.process_time()
        print("accuracy: leave one subject out (a model of at most 5 other subjects, default parameters), "
              "simulated captures of the held-out subject's trials")
        results = {name: loso(name) for name in chosen if name in DATASETS}
        print()
        print_loso(results)
        print(f"(leave one subject out: {time.perf_counter() - start:.0f} s, {time.process_time() - cpu:.0f} s of CPU)")
        print()
    torch.set_num_threads(2)
    rows = []
    if "splits" in chosen:
        print("accuracy, fixed splits (simulated captures of unseen subjects, random heading):")
        rows = accuracy_rows()
    train = running("subject01", "subject02", "subject03")
    start = time.perf_counter()
    model = Labeller().fit(train)
    training = time.perf_counter() - start
    speed = throughput(model)
    if rows:
        print()
        print(f"{'case':<60} {'model':<15} {'capture':<15} {'correct':>9} {'wrong':>8} {'missing':>8}")
        for name, config, condition, correct, wrong, missing in rows:
            print(f"{name:<60} {config:<15} {condition:<15} {correct:9.3%} {wrong:8.3%} {missing:8.3%}")
    print()
    print(f"{'measure (wall-clock seconds, and CPU seconds beside)':<58} {'value':>12} {'CPU':>8} {'target':>10}")
    print(f"{'labelling throughput, 1 core, %d frames x %d points (frames/s)' % (speed['frames'], speed['points']):<58} "
          f"{speed['fps']:>12,.0f} {speed['fps_cpu']:>8,.0f} {'>= 20,000':>10}")
    lines = [(f"  labelling in-process, {n:,} frames, best of 3 (s)", timing, "<= 0.15" if n == SWEEP[0] else "")
            for n, timing in speed["sweep"].items()]
    lines += [("  c3d package: parse the whole file, %d frames (s)" % speed["file_frames"], speed["c3d_parse_s"], ""),
              ("  read_trial: the same file (s)", speed["read_trial_s"], ""),
              ("  autolabel label, whole process, the same file (s)", speed["process_s"], "")]
    for name, timing, target in lines:
        print(f"{name:<58} {timing.wall:>12.3f} {timing.cpu:>8.3f} {target:>10}")
    ratio = Timing(*(ours / parse for ours, parse in zip(speed["process_s"], speed["c3d_parse_s"])))
    print(f"{'  autolabel label / c3d parse':<58} {ratio.wall:>12.1f} {ratio.cpu:>8.1f} {'<= 3':>10}")
    print(f"{'autolabel keys list, whole process (s)':<58} {speed['keys_list_s'].wall:>12.2f} "
          f"{speed['keys_list_s'].cpu:>8.2f} {'< 0.5':>10}")
    print(f"{'training time, %d trials, 2 cores (s)' % len(train):<58} {training:>12.1f} {'':>8} {'<= 60':>10}")


if __name__ == "__main__":
    main()

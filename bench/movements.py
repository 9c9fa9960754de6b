"""Movements beyond gait (issue 12): static trials, other movements than the training's, and the
session's static trial as the subject's calibration. Leave one subject out throughout.

Run with `make bench` (all benchmarks) or `python -m bench.movements`.
"""
from __future__ import annotations

from autolabel.evaluation import Loso, leave_one_subject_out, read_dataset
from autolabel.kinds import movement_kind
from bench.labelling import DATASETS, OPENCAP, RUNNING

HARSH = {"profiles": "harsh"}
MOVEMENTS = {"drop jump", "sit-to-stand", "squat", "static"}  # what a walking model never saw


def _markers(groups, left_out: list[str]) -> list[str]:
    trials = [t for group in groups.values() for t in group]
    return [m for m in trials[0].labels if m not in left_out and all(m in t.labels for t in trials)]


def cases() -> list[tuple[str, str, dict[str, Loso]]]:
    """(data, model, scores per condition) of every case."""
    opencap = read_dataset(OPENCAP, ["*.trc"])
    opencap_markers = _markers(opencap, DATASETS["opencap"][2])
    running = read_dataset(RUNNING, ["Run_*.trc", "static.trc"])
    running_markers = _markers({s: [t for t in g if movement_kind(t.name) == "running"] for s, g in running.items()},
                               DATASETS["running"][2])
    return [
        ("opencap", "walking only", leave_one_subject_out(
            opencap, {"markers": opencap_markers}, {"harsh, every other movement": {**HARSH, "kinds": MOVEMENTS}},
            train_kinds={"walking"})),
        ("opencap", "whole protocol", leave_one_subject_out(
            opencap, {"markers": opencap_markers}, {"harsh, every movement": HARSH})),
        ("running", "runs and statics", leave_one_subject_out(
            running, {"markers": running_markers}, {
                "static trials, clean": {"kinds": {"static"}},
                "static trials, harsh": {**HARSH, "kinds": {"static"}},
                "runs, harsh": {**HARSH, "kinds": {"running"}},
                "runs, harsh, static calibrates": {**HARSH, "kinds": {"running"}, "with_static": True}})),
    ]


def main(argv: list[str] | None = None) -> None:
    print(f"{'data':<8} {'model':<17} {'capture':<32} {'held out':<18} {'right':>8} {'wrong':>7} {'missing':>7} "
          f"{'review':>7} {'w<=m':>4}")
    for data, model, conditions in cases():
        for condition, scores in conditions.items():
            named = [(row["subject"], row) for row in scores.rows]
            named += [(f"worst: {scores.worst['subject']}", scores.worst), ("all subjects", scores.total)]
            named += [(f"kind: {kind}", row) for kind, row in scores.kinds.items()]
            for held_out, r in named:
                print(f"{data:<8} {model:<17} {condition:<32} {held_out:<18} {r['correct']:>8.3%} {r['wrong']:>7.3%} "
                      f"{r['missing']:>7.3%} {r['review_recall']:>7.1%} {'yes' if r['wrong'] <= r['missing'] else 'NO':>4}",
                      flush=True)
    print("targets (issue 12), worst subject: walking-only model on other movements >= 99 % right, <= 0.2 % wrong; "
          "whole protocol >= 99.5 %, <= 0.1 %; static trials >= 99.9 % right; a static trial's calibration no worse")


if __name__ == "__main__":
    main()

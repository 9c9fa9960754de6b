"""Leave one subject out: train on the other subjects, label simulated captures of the held-out one."""
from __future__ import annotations

import fnmatch
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from autolabel.kinds import kind_of, movement_kind
from autolabel.simulate import evaluate, overall
from autolabel.trial import Trial

Progress = Callable[[float, str], None]
TRAINING_SUBJECTS = 5  # at most this many other subjects train each held-out subject's model


@dataclass
class Loso:
    """The scores of one capture condition: `rows`, one per held-out subject (an `overall` of its
    trials, with `subject`, `trained_on` and `training_frames`), the `worst` of them (least right,
    then most wrong), `total`, over all held-out samples, and `kinds`, the total per movement
    kind of the held-out trials (`kind_of`)."""

    rows: list[dict]
    worst: dict
    total: dict
    kinds: dict[str, dict]


def subject_of(trial: Trial, path: str | Path | None = None) -> str:
    """The trial's subject: its own (SUBJECTS:NAMES), else the folder its file lies in."""
    if trial.subject:
        return trial.subject
    if path is None:
        raise ValueError(f"{trial.name}: no subject and no file to take it from")
    return Path(path).resolve().parent.name


def by_subject(trials: list[Trial], paths: list[str | Path] | None = None) -> dict[str, list[Trial]]:
    """Trials grouped by `subject_of`, subjects in sorted order."""
    groups: dict[str, list[Trial]] = {}
    for i, trial in enumerate(trials):
        groups.setdefault(subject_of(trial, paths[i] if paths else None), []).append(trial)
    return dict(sorted(groups.items()))


def dataset_files(folder: str | Path, patterns: list[str] | None = None) -> list[Path]:
    """The trial files of a dataset folder whose subfolders are subjects: those matching any of
    `patterns` (default: every .c3d and .trc file but static trials, see `movement_kind`)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder}: not a folder")
    files = sorted(p for p in folder.glob("*/*") if p.is_file())
    if patterns:
        return [p for p in files if any(fnmatch.fnmatch(p.name, pattern) for pattern in patterns)]
    return [p for p in files if p.suffix.lower() in (".c3d", ".trc")
            and movement_kind(p.name) != "static"]


def read_dataset(folder: str | Path, patterns: list[str] | None = None) -> dict[str, list[Trial]]:
    """The trials of `dataset_files`, grouped by subject."""
    from autolabel.io import read_trial

    files = dataset_files(folder, patterns)
    if not files:
        raise FileNotFoundError(f"{folder}: no trial files in its subject folders")
    return by_subject([read_trial(p) for p in files], files)


def training_subjects(subjects: list[str], held_out: str, at_most: int = TRAINING_SUBJECTS) -> list[str]:
    """The subjects that train the model for `held_out`: the next `at_most` others, in turn."""
    i = subjects.index(held_out)
    return (subjects[i + 1 :] + subjects[:i])[:at_most]


def leave_one_subject_out(groups: dict[str, list[Trial]], params: dict, conditions: dict[str, dict], *,
                          train_kinds: set[str] | None = None, at_most: int = TRAINING_SUBJECTS, seed: int = 0,
                          progress: Progress | None = None) -> dict[str, Loso]:
    """For every subject in turn, fit a `Labeller(**params)` on the trials of (at most `at_most`)
    other subjects (only those of `train_kinds`, movement kinds, if given) and label simulated
    captures of the held-out subject's trials under every condition (name: options of
    `autolabel.simulate.simulate`, e.g. `{"profiles": "harsh"}`, and two of its own: `kinds`,
    the movement kinds labelled (default: all), and `with_static`, whether the subject's static
    trial is labelled first and calibrates the others; subjects without one are left out of
    that condition). Returns the scores of each condition."""
    from autolabel.model import Labeller

    subjects = list(groups)
    if len(subjects) < 2:
        raise ValueError(f"leave one subject out needs two subjects or more, got {subjects}")
    rows: dict[str, list[dict]] = {name: [] for name in conditions}
    trials: dict[str, list[tuple[str, dict]]] = {name: [] for name in conditions}
    for i, subject in enumerate(subjects):
        others = training_subjects(subjects, subject, at_most)
        step = (lambda f, m, i=i, s=subject: progress((i + f) / len(subjects), f"without {s}: {m}")) if progress else None
        model = Labeller(**params).fit([t for s in others for t in groups[s]
                                        if train_kinds is None or kind_of(t) in train_kinds], progress=step)
        for name, options in conditions.items():
            options = dict(options)
            kinds, with_static = options.pop("kinds", None), options.pop("with_static", False)
            tests = [t for t in groups[subject] if kinds is None or kind_of(t) in kinds]
            static = next((t for t in groups[subject] if kind_of(t) == "static"), None)
            if with_static:
                tests = [t for t in tests if t is not static]
            if with_static and static is None or not tests:
                continue
            results = evaluate(model, tests, seed=seed, static=static if with_static else None, **options)
            trials[name] += [(kind_of(t), result) for t, result in zip(tests, results)]
            rows[name].append({"subject": subject, **overall(results, subject), "trained_on": others,
                               "training_frames": model.metrics_["training_frames"]})
    return {name: Loso(r, min(r, key=lambda row: (row["correct"], -row["wrong"])), overall(r, "all subjects"),
                       _by_kind(trials[name])) for name, r in rows.items() if r}


def _by_kind(results: list[tuple[str, dict]]) -> dict[str, dict]:
    """`overall` of per-trial scores, per movement kind of the trials."""
    kinds: dict[str, list[dict]] = {}
    for kind, result in results:
        kinds.setdefault(kind, []).append(result)
    return {kind: overall(group, kind) for kind, group in sorted(kinds.items())}

"""Command-line commands of the method: train, label, evaluate."""
from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import os
import re
import sys
from pathlib import Path

AXES = {"x": 0, "y": 1, "z": 2}
# Training parameters whose options are written out below: their text forms are the command
# line's own. `--ghost-rate` is `autolabel evaluate`'s (ghosts of the simulated captures): the
# training ghost rate keeps its default on the command line.
CUSTOM = {"markers", "vertical", "ghost_rate"}


def _add_options(group, spec: type, skip: set[str] = frozenset()) -> None:
    """One option per parameter declared in `spec` (see autolabel.params), its default left out
    (None) so that the declaration's holds; values are checked as they are parsed."""
    from autolabel.params import ParameterError, check

    for field in dataclasses.fields(spec):
        if field.name in skip:
            continue

        def parse(text: str, name: str = field.name, many: bool = isinstance(field.default, tuple)):
            try:
                value = tuple(int(n) for n in re.split(r"[x,]", text) if n.strip()) if many else float(text)
                return check(spec, name, int(value) if not many and value.is_integer() else value)
            except (ValueError, ParameterError) as error:
                raise argparse.ArgumentTypeError(str(error)) from None

        shown = ",".join(map(str, field.default)) if isinstance(field.default, tuple) else field.default
        group.add_argument(f"--{field.name.replace('_', '-')}", type=parse, metavar=field.name.split("_")[-1].upper(),
                           help=f"{field.metadata['help']} (default: {shown})")


def add_commands(commands: argparse._SubParsersAction) -> None:
    """Register the method's subcommands on the `autolabel` parser."""
    from autolabel.params import LabelOptions, TrainingParams

    model_options = argparse.ArgumentParser(add_help=False)
    group = model_options.add_argument_group("model")
    group.add_argument("--markers", help="marker set: comma-separated labels, or @FILE with one label per line "
                       "(default: the labels common to all training trials)")
    group.add_argument("--vertical", choices=sorted(AXES), help="vertical axis (default: detected)")
    _add_options(group, TrainingParams, skip=CUSTOM)

    train = commands.add_parser("train", parents=[model_options], help="train a model from labelled trials")
    train.add_argument("trials", nargs="+", metavar="TRIAL", help="labelled C3D or TRC files")
    train.add_argument("--out", required=True, metavar="MODEL", help="model file to write")
    train.set_defaults(handler=_train)

    label = commands.add_parser("label", help="label a capture")
    label.add_argument("capture", metavar="CAPTURE", help="unlabelled C3D or TRC file")
    label.add_argument("--model", required=True, help="model file from `autolabel train`")
    label.add_argument("--out", required=True, metavar="LABELLED", help="labelled output (.c3d or .trc)")
    label.add_argument("--report", metavar="REPORT.json", help="write the labelling report here")
    label.add_argument("--static", metavar="STATIC", help="the session's static trial (unlabelled, same subject): "
                       "labelled first, its geometry calibrates the subject for the capture")
    _add_options(label.add_argument_group("labelling"), LabelOptions)
    label.set_defaults(handler=_label)

    evaluate = commands.add_parser("evaluate", parents=[model_options],
                                   help="train on some subjects, label simulated captures of others, score")
    which = evaluate.add_argument_group("trials (--train and --test, or --loso)")
    which.add_argument("--train", nargs="+", metavar="TRIAL", help="labelled training trials")
    which.add_argument("--test", nargs="+", metavar="TRIAL", help="labelled trials to simulate")
    which.add_argument("--loso", nargs="+", metavar="DIR",
                       help="leave one subject out on each dataset DIR, whose subfolders are its subjects: "
                            "train on at most 5 others, label the held-out one, for every subject in turn")
    which.add_argument("--glob", action="append", metavar="PATTERN",
                       help="with --loso, the trial files to take (repeatable; default: every .c3d and .trc "
                            "file but static trials, named *static*, *_ST.* or *calib*)")
    capture = evaluate.add_argument_group("simulated captures")
    capture.add_argument("--profile", type=_profiles, default=(), metavar="NAMES",
                         help="capture profiles, comma-separated: harsh (all of them), short-ghosts, long-ghosts, "
                              "reflections, merges, occlusions, noise, heading")
    capture.add_argument("--as-recorded", action="store_true",
                         help="the captures hold every point of the trials, markers the model lacks included")
    capture.add_argument("--file-format", choices=["trc", "c3d"],
                         help="pass each capture through a file of this format in metres")
    capture.add_argument("--occlusion-rate", type=float, default=0.0, help="occlusions per marker per second")
    capture.add_argument("--occlusion-max", type=float, default=0.3, help="longest occlusion, seconds")
    capture.add_argument("--ghost-rate", type=float, default=0.0, help="transient ghost points per frame")
    capture.add_argument("--heading", default="random", help="heading turn in degrees, or 'random'")
    capture.add_argument("--capture-seed", type=int, default=0, help="seed of the simulated captures")
    capture.add_argument("--enter-leave", type=float, default=0.0,
                         help="seconds over which markers appear one by one at the start and vanish at the end")
    evaluate.add_argument("--gap-lengths", default="0.1,0.2,0.3",
                          help="gap lengths (s) for scoring gap filling on the test trials (not with --loso); "
                               "empty to skip")
    evaluate.set_defaults(handler=_evaluate)

    audit = commands.add_parser("audit", help="check labelled trials against each other for swapped labels")
    audit.add_argument("trials", nargs="+", metavar="TRIAL", help="labelled C3D or TRC files, two or more (a trial's "
                       "subject: its SUBJECTS:NAMES, else the folder it lies in)")
    audit.add_argument("--json", action="store_true", help="print the findings as JSON")
    audit.set_defaults(handler=_audit)


def run(args: argparse.Namespace) -> int:
    """Run a parsed command; errors are one clear line and a non-zero exit code."""
    from autolabel.trial import TrialError

    try:
        return args.handler(args) or 0
    except (TrialError, OSError) as error:
        print(f"autolabel: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("autolabel: interrupted", file=sys.stderr)
        return 130


def _given(args: argparse.Namespace, spec: type) -> dict:
    """The parameters of `spec` given on the command line."""
    return {f.name: getattr(args, f.name) for f in dataclasses.fields(spec)
            if f.name not in CUSTOM and getattr(args, f.name, None) is not None}


def _params(args: argparse.Namespace) -> dict:
    from autolabel.params import TrainingParams

    markers = None
    if args.markers:
        text = Path(args.markers[1:]).read_text() if args.markers.startswith("@") else args.markers.replace(",", "\n")
        markers = [m.strip() for m in text.splitlines() if m.strip()]
    return {"markers": markers, "vertical": AXES.get(args.vertical), **_given(args, TrainingParams)}


def _fit(paths: list[str], params: dict):
    from autolabel import Labeller
    from autolabel.io import read_trial

    trials = [read_trial(path) for path in paths]
    return Labeller(**params).fit(trials)


def _check_outputs(inputs: list[str | None], **outputs: str | None) -> None:
    """Before any work: refuse an output (option=path) whose folder is missing or not writable,
    that is a folder, or that is the same file as an input or another output."""
    taken = {Path(path).resolve(): path for path in inputs if path}
    for option, path in outputs.items():
        if path is None:
            continue
        given, resolved = f"--{option} {path}", Path(path).resolve()
        folder = Path(path).parent
        if not folder.is_dir():
            raise _usage(f"{given}: no such folder {folder}")
        if resolved.is_dir():
            raise _usage(f"{given}: a folder, not a file")
        if not os.access(resolved if resolved.exists() else folder, os.W_OK):
            raise _usage(f"{given}: not writable")
        if resolved in taken:
            raise _usage(f"{given}: the same file as {taken[resolved]} (an output would replace it)")
        taken[resolved] = given


@contextlib.contextmanager
def _whole(*paths: str | None):
    """If writing the outputs `paths` fails part way, remove those of them it created: no partial
    output is left (a file that was there before is never removed)."""
    created = [Path(path) for path in paths if path and not os.path.lexists(path)]
    try:
        yield
    except BaseException:
        for path in created:
            path.unlink(missing_ok=True)
        raise


def _train(args: argparse.Namespace) -> int:
    markers_file = args.markers[1:] if args.markers and args.markers.startswith("@") else None
    _check_outputs([*args.trials, markers_file], out=args.out)
    model = _fit(args.trials, _params(args))
    with _whole(args.out):
        model.save(args.out)
    print(f"wrote {args.out}: {len(model.markers_)} markers, {model.metrics_['training_frames']} training frames")
    return 0


def _label(args: argparse.Namespace) -> int:
    import gc

    gc.disable()  # one capture, then the process ends: its cyclic garbage can wait (0.08 s of a 30,000-frame one)
    _keep_freed_memory()
    from autolabel.io import read_trial, write_trial
    from autolabel.model import Labeller
    from autolabel.params import LabelOptions

    _check_outputs([args.capture, args.static, args.model], out=args.out, report=args.report)
    model = Labeller.load(args.model)
    options = LabelOptions(**_given(args, LabelOptions))
    static = model.label(read_trial(args.static), options=options)[0] if args.static else None
    capture = read_trial(args.capture)
    with _progress_bar("labelling") as progress:
        labelled, report = model.label(capture, progress, options=options, static=static)
    with _whole(args.out, args.report):
        write_trial(args.out, labelled)
        if args.report:
            Path(args.report).write_text(json.dumps(report, indent=1))
    share = sum(m["labelled"] for m in report["markers"].values()) / len(report["markers"])
    print(f"wrote {args.out}: {len(report['markers'])} markers, {share:.1%} of samples labelled, "
          f"{len(report['doubtful_frames'])} doubtful frame ranges")
    return 0


# glibc's mallopt parameters (malloc.h); 32 MiB is its largest mmap threshold on 64-bit systems
M_TRIM_THRESHOLD, M_MMAP_THRESHOLD, MMAP_THRESHOLD_MAX = -1, -3, 32 << 20


def _keep_freed_memory() -> None:
    """Let glibc's malloc keep the memory that labelling frees, for the next array, rather than
    hand it back to the system and fault in fresh pages (a third of the page faults and 0.1 s of
    system time of a 30,000-frame capture). Elsewhere than glibc, nothing."""
    import ctypes

    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, TypeError, AttributeError):
        return
    mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_MAX)  # arrays up to it come from the heap ...
    mallopt(M_TRIM_THRESHOLD, 2**31 - 1)  # ... which is not trimmed (the largest value mallopt takes)


@contextlib.contextmanager
def _progress_bar(description: str):
    """A progress callback that draws a bar on a terminal, or None elsewhere, where tqdm would
    draw none: then tqdm is not imported (0.03 s)."""
    if not sys.stderr.isatty():
        yield None
        return
    from tqdm import tqdm

    with tqdm(total=100, desc=description, unit="%", leave=False) as bar:
        def progress(fraction: float, message: str) -> None:
            bar.set_postfix_str(message)
            bar.update(round(100 * fraction) - bar.n)

        yield progress


def _profiles(text: str) -> tuple[str, ...]:
    from autolabel.simulate import profile_names

    try:
        return profile_names(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def _evaluate(args: argparse.Namespace) -> int:
    from autolabel.evaluation import leave_one_subject_out, read_dataset, subject_of
    from autolabel.io import read_trial
    from autolabel.simulate import evaluate, overall, score_gap_fill

    options = {"profiles": args.profile, "as_recorded": args.as_recorded, "file_format": args.file_format,
               "occlusion_rate": args.occlusion_rate, "occlusion_max": args.occlusion_max,
               "ghost_rate": args.ghost_rate, "enter_leave": args.enter_leave,
               "heading": None if args.heading == "random" else float(args.heading)}
    if args.loso:
        if args.train or args.test:
            raise _usage("--loso trains and tests on every subject in turn: give it without --train and --test")
        for folder in args.loso:
            groups = read_dataset(folder, args.glob)
            print(f"{folder}: leave one subject out, {len(groups)} subjects", flush=True)
            loso = leave_one_subject_out(groups, _params(args), {"": options}, seed=args.capture_seed)[""]
            print(format_table(loso.rows + [loso.total]))
            worst = loso.worst
            print(f"worst subject: {worst['subject']}, {worst['correct']:.3%} right, {worst['wrong']:.3%} wrong")
            print()
        return 0
    if not (args.train and args.test):
        raise _usage("evaluate needs --train and --test, or --loso")
    model = _fit(args.train, _params(args))
    train_subjects = {subject_of(read_trial(p), p) for p in args.train}
    tests = [read_trial(path) for path in args.test]
    for trial, path in zip(tests, args.test):
        if subject_of(trial, path) in train_subjects:
            print(f"warning: {path} is of a training subject ({subject_of(trial, path)})", file=sys.stderr)
    results = evaluate(model, tests, seed=args.capture_seed, **options)
    for result, path in zip(results, args.test):
        result["trial"] = path
    print(format_table(results + [overall(results)]))
    lengths = [float(x) for x in args.gap_lengths.split(",") if x.strip()]
    if lengths:
        print()
        print(f"{'gap s':>6}  {'method':<10}  {'gaps':>5}  {'RMSE mm':>8}  {'p95 mm':>7}")
        for row in score_gap_fill(tests, lengths, seed=args.capture_seed):
            print(f"{row['length']:>6.2f}  {row['method']:<10}  {row['gaps']:>5}  {row['rmse']:>8.1f}  {row['p95']:>7.1f}")
    return 0


def _audit(args: argparse.Namespace) -> int:
    import dataclasses
    import time

    from autolabel.audit import audit
    from autolabel.evaluation import subject_of
    from autolabel.io import read_trial

    if len(args.trials) < 2:
        raise _usage("audit checks trials against each other: give it two trials or more")
    trials = [dataclasses.replace(trial, name=path, subject=subject_of(trial, path))
              for path in args.trials for trial in [read_trial(path)]]
    began = time.perf_counter()
    findings = audit(trials)
    if args.json:
        print(json.dumps(findings, indent=1))
        return 0
    width = max(len(path) for path in args.trials)
    print(f"{'trial':<{width}}  {'labels':<24}  {'frames':>11}  evidence")
    for path in args.trials:
        rows = [f for f in findings if f["trial"] == path]
        for f in rows:
            print(f"{path:<{width}}  {' / '.join(f['labels']):<24}  {f['start']:>5}-{f['stop']:<5}  {f['evidence']}")
        if not rows:
            print(f"{path:<{width}}  none")
    print(f"{len(findings)} suspected swaps in {len({f['trial'] for f in findings})} of {len(trials)} trials "
          f"(frames 0-based, the stop exclusive); audited in {time.perf_counter() - began:.1f} s")
    return 0


def _usage(message: str) -> SystemExit:
    """A usage error: one line and exit code 2."""
    print(f"autolabel: error: {message}", file=sys.stderr)
    return SystemExit(2)


def format_table(results: list[dict]) -> str:
    """Scores as an aligned text table, one row per trial (or held-out subject)."""
    width = max(len(r["trial"]) for r in results)
    extra = all("extra_labelled" in r for r in results)
    lines = [f"{'trial':<{width}}  {'samples':>8}  {'correct':>8}  {'wrong':>7}  {'missing':>7}  {'ends':>7}  "
             f"{'review':>7}  {'flagged':>7}  {'w<=m':>4}" + ("  extra labelled" if extra else "")]
    for r in results:
        lines.append(f"{r['trial']:<{width}}  {r['samples']:>8}  {r['correct']:>8.3%}  {r['wrong']:>7.3%}  "
                     f"{r['missing']:>7.3%}  {r['ends']:>7.1%}  {r['review_recall']:>7.1%}  {r['flagged']:>7.1%}  "
                     f"{'yes' if r['wrong'] <= r['missing'] else 'NO':>4}" + (f"  {r['extra_labelled']:>14}" if extra else ""))
    lines.append("ends: markers labelled right in their first and last seen frame; review: wrong samples in the "
                 "report's review ranges; flagged: frames in them; w<=m: wrong at most missing")
    return "\n".join(lines)

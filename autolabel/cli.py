"""Command-line commands of the method: train, label, evaluate."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

AXES = {"x": 0, "y": 1, "z": 2}


def add_commands(commands: argparse._SubParsersAction) -> None:
    """Register the method's subcommands on the `autolabel` parser."""
    model_options = argparse.ArgumentParser(add_help=False)
    group = model_options.add_argument_group("model")
    group.add_argument("--markers", help="marker set: comma-separated labels, or @FILE with one label per line "
                       "(default: the labels common to all training trials)")
    group.add_argument("--vertical", choices=sorted(AXES), help="vertical axis (default: detected)")
    group.add_argument("--grid", default="6x4x6", help="sensor grid, forward x left x up (paper: 3x2x2)")
    group.add_argument("--hidden", default="256,256", help="hidden layer widths (paper: one layer, e.g. 64)")
    group.add_argument("--epochs", type=int, default=60, help="passes over the training frames")
    group.add_argument("--seed", type=int, default=0, help="random seed")

    train = commands.add_parser("train", parents=[model_options], help="train a model from labelled trials")
    train.add_argument("trials", nargs="+", metavar="TRIAL", help="labelled C3D or TRC files")
    train.add_argument("--out", required=True, metavar="MODEL", help="model file to write")
    train.set_defaults(handler=_train)

    label = commands.add_parser("label", help="label a capture")
    label.add_argument("capture", metavar="CAPTURE", help="unlabelled C3D or TRC file")
    label.add_argument("--model", required=True, help="model file from `autolabel train`")
    label.add_argument("--out", required=True, metavar="LABELLED", help="labelled output (.c3d or .trc)")
    label.add_argument("--report", metavar="REPORT.json", help="write the labelling report here")
    label.add_argument("--min-confidence", type=float, metavar="C",
                       help="leave fragments labelled with less confidence (0-1) unlabelled (default: the model's, 0)")
    label.set_defaults(handler=_label)

    evaluate = commands.add_parser("evaluate", parents=[model_options],
                                   help="train on some subjects, label simulated captures of others, score")
    evaluate.add_argument("--train", nargs="+", required=True, metavar="TRIAL", help="labelled training trials")
    evaluate.add_argument("--test", nargs="+", required=True, metavar="TRIAL", help="labelled trials to simulate")
    evaluate.add_argument("--occlusion-rate", type=float, default=0.0, help="occlusions per marker per second")
    evaluate.add_argument("--occlusion-max", type=float, default=0.3, help="longest occlusion, seconds")
    evaluate.add_argument("--ghost-rate", type=float, default=0.0, help="transient ghost points per frame")
    evaluate.add_argument("--heading", default="random", help="heading turn in degrees, or 'random'")
    evaluate.add_argument("--capture-seed", type=int, default=0, help="seed of the simulated captures")
    evaluate.add_argument("--enter-leave", type=float, default=0.0,
                          help="seconds over which markers appear one by one at the start and vanish at the end")
    evaluate.add_argument("--gap-lengths", default="0.1,0.2,0.3",
                          help="gap lengths (s) for scoring gap filling on the test trials; empty to skip")
    evaluate.set_defaults(handler=_evaluate)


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


def _params(args: argparse.Namespace) -> dict:
    try:
        grid = tuple(int(n) for n in args.grid.lower().split("x"))
        hidden = tuple(int(n) for n in args.hidden.split(",") if n.strip())
    except ValueError:
        raise _usage(f"--grid must look like 6x4x6 and --hidden like 256,256 (got {args.grid!r}, {args.hidden!r})")
    if len(grid) != 3 or min(grid) < 1:
        raise _usage(f"--grid needs three positive counts, got {args.grid!r}")
    markers = None
    if args.markers:
        text = Path(args.markers[1:]).read_text() if args.markers.startswith("@") else args.markers.replace(",", "\n")
        markers = [m.strip() for m in text.splitlines() if m.strip()]
    return {"markers": markers, "vertical": AXES.get(args.vertical), "grid": grid, "hidden": hidden,
            "epochs": args.epochs, "seed": args.seed}


def _usage(message: str) -> Exception:
    from autolabel.trial import TrialError

    return TrialError(message)


def _fit(paths: list[str], params: dict):
    from autolabel import Labeller
    from autolabel.io import read_trial

    trials = [read_trial(path) for path in paths]
    return Labeller(**params).fit(trials)


def _train(args: argparse.Namespace) -> int:
    model = _fit(args.trials, _params(args))
    model.save(args.out)
    print(f"wrote {args.out}: {len(model.markers_)} markers, {model.metrics_['training_frames']} training frames")
    return 0


def _label(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from autolabel import Labeller
    from autolabel.io import read_trial, write_trial

    model = Labeller.load(args.model)
    if args.min_confidence is not None:
        model.min_confidence = args.min_confidence
    capture = read_trial(args.capture)
    with tqdm(total=100, desc="labelling", unit="%", disable=None, leave=False) as bar:
        def progress(fraction: float, message: str) -> None:
            bar.set_postfix_str(message)
            bar.update(round(100 * fraction) - bar.n)

        labelled, report = model.label(capture, progress)
    write_trial(args.out, labelled)
    if args.report:
        Path(args.report).write_text(json.dumps(report, indent=1))
    share = sum(m["labelled"] for m in report["markers"].values()) / len(report["markers"])
    print(f"wrote {args.out}: {len(report['markers'])} markers, {share:.1%} of samples labelled, "
          f"{len(report['doubtful_frames'])} doubtful frame ranges")
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    from autolabel.io import read_trial
    from autolabel.simulate import evaluate, overall, score_gap_fill

    heading = None if args.heading == "random" else float(args.heading)
    model = _fit(args.train, _params(args))
    train_subjects = {_subject(read_trial(p), p) for p in args.train}
    tests = [read_trial(path) for path in args.test]
    for trial, path in zip(tests, args.test):
        if _subject(trial, path) in train_subjects:
            print(f"warning: {path} is of a training subject ({_subject(trial, path)})", file=sys.stderr)
    results = evaluate(model, tests, seed=args.capture_seed, occlusion_rate=args.occlusion_rate,
                       occlusion_max=args.occlusion_max, ghost_rate=args.ghost_rate, heading=heading,
                       enter_leave=args.enter_leave)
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


def format_table(results: list[dict]) -> str:
    """Scores as an aligned text table, one row per trial."""
    width = max(len(r["trial"]) for r in results)
    lines = [f"{'trial':<{width}}  {'samples':>8}  {'correct':>8}  {'wrong':>7}  {'missing':>7}  {'ends':>7}"]
    for r in results:
        lines.append(f"{r['trial']:<{width}}  {r['samples']:>8}  {r['correct']:>8.3%}  {r['wrong']:>7.3%}  "
                     f"{r['missing']:>7.3%}  {r['ends']:>7.1%}")
    lines.append("ends: markers labelled correctly in the first and the last frame in which they are seen")
    return "\n".join(lines)


def _subject(trial, path: str) -> str:
    """The trial's subject: its SUBJECTS:NAMES, or else the folder it lies in."""
    return trial.subject or Path(path).resolve().parent.name

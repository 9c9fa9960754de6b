"""OpenSim TRC marker files: tab-separated text, five header lines, then one row per frame."""
from __future__ import annotations

import io
import re

import numpy as np

from autolabel.c3dio import TO_MM
from autolabel.trial import Limits, Trial, TrialError

EXTRA = re.compile(r"\*\d+")  # points assigned to no marker: `*0`, `*1`, ...


def _cells(line: str) -> list[str]:
    return [cell.strip() for cell in line.split("\t")]


def read_trc(name: str, data: bytes, limits: Limits = Limits()) -> Trial:
    """Markers of a TRC file in mm; blank cells (gaps) become NaN."""
    lines = data.decode("utf-8", errors="replace").splitlines()
    if len(lines) < 5 or not lines[0].startswith("PathFileType"):
        raise TrialError(f"{name}: not a TRC file (no PathFileType header line)")
    header = dict(zip(_cells(lines[1]), _cells(lines[2])))
    if "DataRate" not in header or "Units" not in header:
        raise TrialError(f"{name}: the TRC header lacks DataRate or Units")
    unit = header["Units"].lower()
    if unit not in TO_MM:
        raise TrialError(f"{name}: unknown TRC Units {header['Units']!r}")
    labels = _cells(lines[3])[2::3]
    while labels and not labels[-1]:
        labels.pop()
    rows = [line for line in lines[5:] if line.strip()]
    if not labels or not rows:
        raise TrialError(f"{name}: the TRC file holds no markers or no frames")
    limits.check_size(name, len(rows), len(labels))
    width = 2 + 3 * len(labels)
    table = np.full((len(rows), width), np.nan)
    for i, row in enumerate(rows):
        cells = row.split("\t", width)[:width]
        table[i, : len(cells)] = [float(cell) if cell.strip() else np.nan for cell in cells]
    return Trial(
        labels=labels,
        points=table[:, 2:].reshape(len(rows), len(labels), 3) * TO_MM[unit],
        rate=float(header["DataRate"]),
        first_frame=int(table[0, 0]),
        name=name,
    )


def trc_bytes(trial: Trial, name: str) -> bytes:
    """A TRC file (mm) of the labelled markers, without the `*N` extras; gaps are left blank."""
    keep = [i for i, label in enumerate(trial.labels) if not EXTRA.fullmatch(label)]
    labels = [trial.labels[i] for i in keep]
    frames, n = trial.n_frames, len(labels)
    rate = f"{trial.rate:g}"
    lines = [
        f"PathFileType\t4\t(X/Y/Z)\t{name}",
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames",
        f"{rate}\t{rate}\t{frames}\t{n}\tmm\t{rate}\t{trial.first_frame}\t{frames}",
        "Frame#\tTime\t" + "\t\t\t".join(labels) + "\t\t",
        "\t\t" + "".join(f"X{i}\tY{i}\tZ{i}\t" for i in range(1, n + 1)),
        "",
    ]
    numbers = trial.first_frame + np.arange(frames)
    table = np.column_stack([numbers, (numbers - 1) / trial.rate, trial.points[:, keep].reshape(frames, 3 * n)])
    body = io.StringIO()
    np.savetxt(body, table, fmt=["%d", "%.6f"] + ["%.6f"] * (3 * n), delimiter="\t")
    return ("\n".join(lines) + "\n" + body.getvalue().replace("nan", "")).encode()

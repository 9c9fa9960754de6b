"""Movement kinds of trials (static, walking, squat, ...), told by their file names."""
from __future__ import annotations

import fnmatch
from pathlib import PurePath
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from autolabel.trial import Trial

KINDS = (  # movement kinds, and the file-name patterns (lower case) that tell them
    ("static", ("*static*", "*_st.*", "*calib*")),
    ("walking", ("*walk*", "*gait*")),
    ("running", ("*run*",)),
    ("drop jump", ("dj*", "*drop*")),
    ("sit-to-stand", ("sts*", "*sit*")),
    ("squat", ("*squat*",)),
    ("jump", ("*jump*", "*hop*")),
)
UNKNOWN = "unknown"


def movement_kind(file_name: str) -> str:
    """The movement kind of a trial, from its file name (`KINDS`), or `UNKNOWN`."""
    name = PurePath(file_name).name.lower()
    return next((kind for kind, patterns in KINDS if any(fnmatch.fnmatch(name, p) for p in patterns)), UNKNOWN)


def kind_of(trial: Trial) -> str:
    """The trial's movement kind: its own, else from its file name."""
    return trial.kind or movement_kind(trial.name)

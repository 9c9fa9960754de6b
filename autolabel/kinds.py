"""Movement kinds of trials (static, walking, squat, ...), told by their file names."""
from __future__ import annotations

import fnmatch
from pathlib import PurePath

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

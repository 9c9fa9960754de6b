"""Logging set-up shared by the service and the workers."""
from __future__ import annotations

import logging


def configure_logging(level: str) -> None:
    """Log to stderr, one line per event, with the process name and id."""
    logging.basicConfig(
        level=level.upper(),
        format="%(asctime)s %(levelname)s %(processName)s[%(process)d] %(name)s: %(message)s",
        force=True,
    )

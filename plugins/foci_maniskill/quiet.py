"""Keep the simulator's routine noise off the terminal: SwiftShader's "WARNING: UNSUPPORTED"
lines (written by the driver to file descriptor 2 each time a device is created) and
ManiSkill's "No initial pose set" warnings (its envs build goal markers without one). Anything
else they write still comes through; `FOCI_DEBUG=1` shows everything."""

from __future__ import annotations

import contextlib
import logging
import os
import re
import sys
import tempfile
from collections.abc import Iterator

DRIVER_NOISE = re.compile(rb"WARNING: UNSUPPORTED")


def _debugging() -> bool:
    return os.environ.get("FOCI_DEBUG", "").strip() not in ("", "0")


@contextlib.contextmanager
def native_stderr_filtered(drop: re.Pattern = DRIVER_NOISE) -> Iterator[None]:
    """What native code writes to fd 2 inside the block, less the lines matching `drop`
    (written out when the block ends)."""
    if _debugging():
        yield
        return
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as sink:
        os.dup2(sink.fileno(), 2)
        try:
            yield
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            kept = [line for line in sink.read().splitlines(keepends=True) if not drop.search(line)]
            if kept:
                os.write(2, b"".join(kept))


class _NoInitialPose(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        return not str(record.getMessage()).startswith("No initial pose set")


def quiet_maniskill_logger() -> None:
    if _debugging():
        return
    for name in ("mani_skill ", "mani_skill"):  # ManiSkill 3.0 names its logger with a trailing space
        logger = logging.getLogger(name)
        if not any(isinstance(f, _NoInitialPose) for f in logger.filters):
            logger.addFilter(_NoInitialPose())

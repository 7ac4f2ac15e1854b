"""pybullet, imported without the banner its C code prints on import (it would clutter CLI output)."""

from __future__ import annotations

import os
import sys


def _quiet_import():
    try:
        fd = sys.stderr.fileno()
    except (AttributeError, OSError, ValueError):  # no real stderr (e.g. captured): import as is
        import pybullet

        return pybullet
    saved = os.dup(fd)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        sys.stderr.flush()
        os.dup2(devnull, fd)
        import pybullet
    finally:
        os.dup2(saved, fd)
        os.close(saved)
        os.close(devnull)
    return pybullet


p = _quiet_import()

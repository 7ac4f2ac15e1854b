"""The pipeline: collect, augment, train, evaluate, and the tools around them."""

from __future__ import annotations

from importlib import metadata as importlib_metadata


def package_version() -> str:
    """The installed mde-pipeline's version, recorded in every episode and printed by `pipe --version`."""
    try:
        return importlib_metadata.version("mde-pipeline")
    except importlib_metadata.PackageNotFoundError:
        return "unknown"

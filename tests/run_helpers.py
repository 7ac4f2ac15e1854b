"""Comparing two run directories episode by episode, as determinism and resume tests do."""

from __future__ import annotations

from pathlib import Path

from pipeline.inspect import episode_fingerprint
from pipeline.runs.manifest import EPISODES, read_manifest

TIMING_MANIFEST_KEYS = ("sha256", "wall_time_s", "planning_time_s")  # differ between identical episodes


def fingerprints(run: Path) -> dict[str, str]:
    return {p.name: episode_fingerprint(p) for p in sorted((run / EPISODES).glob("*.mcap"))}


def manifest_content(run: Path) -> list[dict]:
    entries, bad = read_manifest(run)
    assert bad == 0
    return sorted(({k: v for k, v in e.items() if k not in TIMING_MANIFEST_KEYS} for e in entries),
                  key=lambda e: e["episode"])

"""Comparing two run directories episode by episode, as determinism and resume tests do, and a
directory before and after a command that must leave it untouched."""

from __future__ import annotations

from pathlib import Path

from pipeline.inspect import episode_fingerprint
from pipeline.runs.manifest import EPISODES, read_manifest
from planner.digest import sha256_file

TIMING_MANIFEST_KEYS = ("sha256", "wall_time_s", "planning_time_s")  # differ between identical episodes


def fingerprints(run: Path) -> dict[str, str]:
    return {p.name: episode_fingerprint(p) for p in sorted((run / EPISODES).glob("*.mcap"))}


def manifest_content(run: Path) -> list[dict]:
    entries, bad = read_manifest(run)
    assert bad == 0
    return sorted(({k: v for k, v in e.items() if k not in TIMING_MANIFEST_KEYS} for e in entries),
                  key=lambda e: e["episode"])


def snapshot(root: Path) -> dict[str, tuple[int, int, str]]:
    """Every file and directory under root with size, mtime and content hash."""
    out = {}
    for p in sorted(root.rglob("*")):
        st = p.stat()
        digest = sha256_file(p) if p.is_file() else "dir"
        out[p.relative_to(root).as_posix()] = (st.st_size if p.is_file() else 0, st.st_mtime_ns, digest)
    return out

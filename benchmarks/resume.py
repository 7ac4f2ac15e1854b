"""Stop `pipe reproduce` at several moments (SIGKILL, or Ctrl-C), resume it, and compare what it made
with a reproduction that ran through: the claim that interrupted runs resume and lose nothing.

    ./run python benchmarks/resume.py [--recipe small] [--rounds 2] [--stops 7,20,40,60,90,120]
                                      [--signal kill|int] [--work DIR]

Each stop runs the reproduction in its own process group and sends the signal to the whole group
at that many seconds (as a terminal's Ctrl-C, or a machine that loses power, would), then reruns the
same command to its end, alternating 1 and 2 workers (a resume may use other workers). Every file of
the two output trees is compared: tables and MDE weights byte for byte, episodes by their content
(`pipeline.inspect.episode_content`), JSON files by their values; wall-clock measurements, the
output folder's own path and the order of log lines (completion order) aside. Reports (Markdown,
PNG) are not compared. Exit code 1 when any tree differs.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

from pipeline.inspect import TIMING_KEYS, episode_content
from pipeline.runs.format import dumps
from planner.digest import sha256_file
from arguments import count, seconds  # benchmarks/ is on the path when a script runs

SIGNALS = {"kill": signal.SIGKILL, "int": signal.SIGINT}
NOT_COMPARED = {".md", ".png", ".log"}  # reports: they quote wall times


def _measured(key: str) -> bool:
    """Keys that hold wall-clock measurements, or digests of files that hold them."""
    return (key in TIMING_KEYS or key.endswith("_time_s") or key.startswith(("planning_time_s", "time_in"))
            or key == "sha256")


def _values(value):
    if isinstance(value, dict):
        return {k: _values(v) for k, v in value.items() if not _measured(k)}
    if isinstance(value, list):
        return [_values(v) for v in value]
    return value


def _rooted(text: str, roots: tuple[Path, ...]) -> str:
    for root in sorted(roots, key=lambda r: -len(str(r))):  # the output folders' own paths, which episodes and reports record
        text = text.replace(str(root), "<OUT>")
    return text


def content(path: Path, roots: tuple[Path, ...]):
    """What must agree between two reproductions in `path`, with output folders `roots`."""
    if path.suffix == ".mcap":
        return _rooted(dumps(episode_content(path)), roots)
    if path.suffix == ".json":
        return _rooted(dumps(_values(json.loads(path.read_text()))), roots)
    if path.suffix == ".jsonl":  # manifests and trials: lines in completion order
        return sorted(_rooted(dumps(_values(json.loads(line))), roots) for line in path.read_text().splitlines() if line)
    return sha256_file(path)


def differences(a: Path, b: Path) -> tuple[int, list[str]]:
    """Files compared, and the relative paths that differ or exist in one tree only."""
    files_a = {p.relative_to(a) for p in a.rglob("*") if p.is_file() and p.suffix not in NOT_COMPARED}
    files_b = {p.relative_to(b) for p in b.rglob("*") if p.is_file() and p.suffix not in NOT_COMPARED}
    found = [f"only in one: {r}" for r in sorted(files_a ^ files_b)]
    found += [str(r) for r in sorted(files_a & files_b) if content(a / r, (a, b)) != content(b / r, (a, b))]
    return len(files_a & files_b), found


def reproduce(out: Path, args, workers: int) -> subprocess.Popen:
    command = ["pipe", "reproduce", "--recipe", args.recipe, "--rounds", str(args.rounds), "--out", str(out),
               "--workers", str(workers), "--quiet"]
    with open(out.with_name(out.name + ".log"), "ab") as log:  # the child keeps its own copy
        return subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--recipe", default="small", help="recipe of the reproduction (default: small)")
    ap.add_argument("--rounds", type=count(1), default=2, help="collection rounds (default: 2)")
    ap.add_argument("--stops", default="7,20,40,60,90,120",
                    help="comma-separated seconds after the start at which each run is stopped")
    ap.add_argument("--signal", choices=sorted(SIGNALS), default="kill", help="kill (SIGKILL) or int (Ctrl-C)")
    ap.add_argument("--work", type=Path, default=Path("out/resume-benchmark"),
                    help="folder for the reference and the stopped runs (reused: the reference is kept)")
    args = ap.parse_args()
    sys.stdout.reconfigure(line_buffering=True)  # each stop's line as it is measured, also into a log
    try:
        stops = [seconds(s) for s in args.stops.split(",")]
    except argparse.ArgumentTypeError as e:
        ap.error(f"--stops: {e}")
    if args.work.exists() and not args.work.is_dir():
        ap.error(f"--work {args.work} is a file; give a folder")
    args.work.mkdir(parents=True, exist_ok=True)
    reference = args.work / "reference"
    started = time.perf_counter()
    if reproduce(reference, args, 1).wait() != 0:
        sys.exit(f"the reference reproduction failed: see {reference}.log")
    print(f"reference: {reference} ({time.perf_counter() - started:.0f} s)")
    print(f"{'stop s':>7} {'signal':>6} {'exit':>5} {'resumed':>8} {'workers':>7} {'files':>6} {'differ':>6}")
    failed = False
    for k, stop in enumerate(stops):
        out = args.work / f"stop-{stop:g}-{args.signal}"
        shutil.rmtree(out, ignore_errors=True)
        out.with_name(out.name + ".log").unlink(missing_ok=True)
        run = reproduce(out, args, 1)
        try:
            run.wait(timeout=stop)
            stopped = False  # it ended before the stop
        except subprocess.TimeoutExpired:
            os.killpg(run.pid, SIGNALS[args.signal])
            stopped = True
        first = run.wait()
        workers = 1 + k % 2
        resumed = reproduce(out, args, workers).wait()
        n, found = differences(reference, out)
        failed |= bool(found) or resumed != 0
        print(f"{stop:>7g} {args.signal if stopped else '-':>6} {first:>5} {resumed:>8} {workers:>7} {n:>6} "
              f"{len(found):>6}")
        for line in found[:10]:
            print(f"        differs: {line}")
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()

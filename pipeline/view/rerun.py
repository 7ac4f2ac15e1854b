"""`pipe view`: builds one rerun recording (rerun-sdk 0.41) of a run, an episode or an evaluation.

The .rrd is written under a temporary name and renamed when complete, so a damaged episode halfway
through a run leaves no half recording behind. Episodes of a run are laid end to end on
`sim_time`, `EPISODE_GAP_S` apart; a single episode keeps its own simulated time.
"""

from __future__ import annotations

import errno
import os
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import rerun as rr
import rerun.blueprint as rrb

from pipeline import atomic
from pipeline.reporting import SILENT, Reporter
from pipeline.runs.format import EpisodeFileError
from pipeline.runs.reader import read_episode, read_frames
from pipeline.view.episode import EpisodeLogger, MdeLookup
from pipeline.view.search import SearchLogger
from pipeline.view.sources import ViewSource, resolve
from planner.errors import UserError
from planner.schema import Bool, request

APPLICATION_ID = "mde-pipeline"
EPISODE_GAP_S = 1.0
TMP_SUFFIX = ".tmp"


@request
class ViewRequest:
    path: Path
    save: Path | None = None
    spawn: Bool = False
    mdes: Path | None = None

    OPTIONS: ClassVar[dict[str, str]] = {"path": "PATH"}

    def __post_init__(self) -> None:
        if self.save is not None:
            save = self.save
            if save.suffix != ".rrd":
                raise UserError(f"--save {save}: the recording file must end in .rrd")
            if save.is_dir():
                raise UserError(f"--save {save} is a directory; give a file name ending in .rrd")
            parent = atomic.nearest_existing(save.parent)
            if not parent.is_dir():
                raise UserError(f"--save {save} lies under {parent}, which is a file; choose another path")
        if self.mdes is not None and not self.mdes.is_dir():
            raise UserError(f"--mdes {self.mdes} is not a directory; give the directory written by `pipe train`")


@dataclass
class ViewSummary:
    saved: Path | None
    spawned: bool
    episodes: int = 0
    transitions: int = 0
    trials: int = 0
    trees: int = 0
    tree_nodes: int = 0


def _blueprint(src: ViewSource) -> rrb.Blueprint:
    """Scene and plots side by side; an evaluation adds its search trees and statistics as tabs."""
    scenes: list = [rrb.Spatial3DView(origin="world", name="scene")] if src.episodes else []
    plots: list = []
    if src.episodes:
        plots += [rrb.TimeSeriesView(origin="plots/deviation", name="deviation per model (m)"),
                  rrb.TimeSeriesView(origin="plots/mde", name="MDE vs true deviation (m)")]
    if src.trials:
        scenes.append(rrb.Spatial3DView(origin="search", name="search trees"))
        plots.append(rrb.TimeSeriesView(origin="plots/eval", name="planner statistics per trial"))
    plots.append(rrb.TextLogView(origin="log", name="log"))
    return rrb.Blueprint(
        rrb.Horizontal(rrb.Tabs(*scenes), rrb.Vertical(*plots), column_shares=[3, 2]),
        collapse_panels=True,
    )


def _output(req: ViewRequest, src: ViewSource) -> Path | None:
    """Where the recording goes, refused before any episode is read when its folder is not writable
    (a run on a read-only share: the default file next to it cannot be made)."""
    if req.save is None and req.spawn:
        return None
    out = Path(req.save) if req.save is not None else src.default_output()
    folder = atomic.nearest_existing(out.parent)
    if not atomic.writable(folder):
        where = f"--save {out}" if req.save is not None else f"the recording next to {req.path} ({out})"
        raise UserError(f"{where}: {folder} is not writable; give --save FILE.rrd in a writable folder")
    return out


def _open_stream(src: ViewSource, out: Path | None, spawn: bool) -> rr.RecordingStream:
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=f"view-{src.path.resolve().name}")
    rec.set_log_time_enabled(False)  # wall-clock logging time says nothing about the episodes
    rec.set_log_tick_enabled(False)
    sinks = []
    if spawn:
        try:
            rec.spawn(connect=False)
        except Exception as e:  # no display, no viewer binary
            first = (str(e).strip().splitlines() or [""])[0]
            raise UserError(f"could not start the rerun viewer ({type(e).__name__}: {first}); "
                            "use --save FILE.rrd instead") from None
        sinks.append(rr.GrpcSink())
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        sinks.append(rr.FileSink(str(out.with_name(out.name + TMP_SUFFIX))))
    rec.set_sinks(*sinks, default_blueprint=_blueprint(src))
    return rec


def _log_episodes(rec: rr.RecordingStream, src: ViewSource, req: ViewRequest, summary: ViewSummary,
                  progress: Reporter) -> None:
    logger = EpisodeLogger(rec, MdeLookup(Path(req.mdes)) if req.mdes is not None else None)
    t0 = 0.0
    progress.start("view", len(src.episodes))
    for ref in src.episodes:
        try:
            ep = read_episode(ref.path)
            frames = read_frames(ref.path)
        except EpisodeFileError as e:
            raise UserError(str(e)) from None
        end = logger.log_episode(ref.label, ep, frames, t0)
        t0 = end + EPISODE_GAP_S
        summary.episodes += 1
        summary.transitions += len(ep.transitions)
        progress.advance(ref.label)


def build_recording(req: ViewRequest, *, progress: Reporter = SILENT) -> ViewSummary:
    src = resolve(req.path)
    if req.mdes is not None and not src.episodes:  # they would be ignored: trials hold no episodes to plot
        raise UserError(f"--mdes {req.mdes}: {req.path} holds trials, no episodes, and the MDE plots are of episodes' "
                        "deviations; give --mdes with a run directory or an episode .mcap")
    out = _output(req, src)
    summary = ViewSummary(saved=out, spawned=req.spawn)
    rec = _open_stream(src, out, req.spawn)
    tmp = None if out is None else out.with_name(out.name + TMP_SUFFIX)
    try:
        _log_episodes(rec, src, req, summary, progress)
        search = SearchLogger(rec)
        for k, trial in enumerate(src.trials):
            search.log_trial(k, trial)
        summary.trials, summary.trees, summary.tree_nodes = len(src.trials), search.trees, search.nodes
        try:
            rec.flush()
        except RuntimeError as e:
            first = (str(e).strip().splitlines() or [""])[0]
            if req.spawn:  # the spawned viewer never came up (no display) or went away
                raise UserError(f"could not stream to the rerun viewer ({first}); use --save FILE.rrd instead") from None
            # only the file sink is left: rerun's own log (above) says why, e.g. a full disk
            raise OSError(errno.EIO, f"could not write the recording ({first})", str(out)) from None
    except BaseException:
        rec.disconnect()
        if tmp is not None:
            tmp.unlink(missing_ok=True)
        raise
    rec.disconnect()
    if tmp is not None and out is not None:
        atomic.fsync_file(tmp)
        os.replace(tmp, out)
        atomic.fsync_dir(out.parent)
    return summary

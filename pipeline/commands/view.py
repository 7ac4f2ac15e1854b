"""`pipe view`: a rerun recording of episodes (3-D scene, model ghosts, deviation plots) or of an evaluation."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from pipeline.commands.app import app
from pipeline.commands.progress import progress_bars


@app.command("view", short_help="Record runs, episodes or evaluations for the rerun viewer.")
def view_cmd(
    path: Path = typer.Argument(..., metavar="PATH", help="A run directory (manifest.jsonl, episodes/), one episode .mcap, or an "
                                "evaluation directory (trials.jsonl)."),
    save: Optional[Path] = typer.Option(None, "--save", help="Write the recording to this .rrd file (no viewer "
                                        "needed). Without --save and --spawn it goes next to PATH."),
    spawn: bool = typer.Option(False, "--spawn", help="Open the rerun viewer and stream the recording to it "
                               "(needs a display)."),
    mdes: Optional[Path] = typer.Option(None, "--mdes", help="MDE directory from `pipe train`: also plot each "
                                        "model's predicted deviation against the true one, with the dmax line."),
    quiet: bool = typer.Option(False, "--quiet", help="No progress bar."),
) -> None:
    """Build a rerun recording over simulated time: the Panda, rods and box or chest/drawer from /tf; for
    every executed skill each model's predicted rod, drawer and hand poses as translucent ghosts beside the
    observed ones; deviation per model (plots/deviation/<model>); and for an evaluation directory the
    planner's search trees. Episodes of a run are laid end to end on the sim_time timeline."""
    from pipeline.view.rerun import ViewRequest, build_recording

    req = ViewRequest(path=path, save=save, spawn=spawn, mdes=mdes)
    with progress_bars(quiet) as progress:
        summary = build_recording(req, progress=progress)
    typer.echo(f"{summary.episodes} episode(s), {summary.transitions} transitions, {summary.trials} trial(s)"
               + (f", {summary.trees} search tree(s) of {summary.tree_nodes} expanded states" if summary.trees else ""))
    if summary.saved is not None:
        typer.echo(f"saved the recording to {summary.saved}; open it with: rerun {summary.saved}")
    if summary.spawned:
        typer.echo("streamed to the rerun viewer")

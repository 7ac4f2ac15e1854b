"""`pipe import-bag` and `pipe export-bag`: robot recordings in and out of the run format."""

from __future__ import annotations

from pathlib import Path

import typer

from pipeline.commands import options
from pipeline.commands.app import app
from pipeline.commands.progress import progress_bars


@app.command("import-bag", short_help="Turn a robot's recording (ROS 1 bag, rosbag2, MCAP) into a run.")
def import_bag_cmd(
    bags: list[Path] = typer.Argument(..., metavar="BAG...", help="Recordings to import, one episode each: ROS 1 .bag files, "
                                      "rosbag2 folders or ROS 2 .mcap files."),
    mapping: Path = typer.Option(..., "--mapping", help="TOML file naming the task, the pose/gripper topics and "
                                 "the skills (see docs/import-bag.md)."),
    out: Path = options.out_dir(..., help="Run directory to create (episodes/*.mcap, manifest.jsonl, run.json); "
                             "it must not exist unless --append is given.", kind="run"),
    append: bool = typer.Option(False, "--append", help="Add the episodes to an existing imported run of the same "
                                "task instead of refusing."),
    quiet: bool = typer.Option(False, "--quiet", help="No progress bar."),
) -> None:
    """Turn robot recordings into a run directory: at every skill's start and end the state is the latest
    pose of each mapped topic, and every model of the task predicts the skill's outcome from the start
    state (deviation and compute time recorded as `pipe collect` does), so MDEs train on real transitions.
    Nothing is written unless every bag imports."""
    from pipeline.bags.importer import ImportRequest, import_bags

    with progress_bars(quiet) as progress:
        summary = import_bags(ImportRequest(tuple(bags), mapping, out, append), progress=progress)
    n = sum(e["n_transitions"] for e in summary.entries)
    typer.echo(f"imported {len(summary.entries)} episode(s), {n} transitions into {summary.run_dir}")


@app.command("export-bag", short_help="Write a run as a rosbag2 folder (MCAP storage) for ROS 2.")
def export_bag_cmd(
    run: Path = typer.Argument(..., metavar="RUN", help="Run directory (from `pipe collect` or `pipe import-bag`)."),
    out: Path = options.out_dir(..., help="rosbag2 folder to create (MCAP storage); refused if it exists, unless "
                                "it is this run's finished export of the same episode files (then nothing is written)."),
    quiet: bool = typer.Option(False, "--quiet", help="No progress bar."),
) -> None:
    """Write a run's episodes as one rosbag2 folder (MCAP storage, bag version 9) with /tf, /joint_states,
    /mde/transition and /mde/plan, the episodes laid end to end in time, for replay with `ros2 bag play`."""
    from pipeline.bags.exporter import ExportRequest, export_run

    with progress_bars(quiet) as progress:
        s = export_run(ExportRequest(run, out), progress=progress)
    if s.already:
        typer.echo(f"{s.out} already holds this export of {run} ({len(s.episodes)} episode(s), the same files); "
                   f"nothing written")
        return
    typer.echo(f"wrote {s.messages} messages of {len(s.episodes)} episode(s), {s.duration_s:.1f} s, to {s.out}")

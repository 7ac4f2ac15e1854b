"""What `pipe --help` and `pipe --version` promise: every command and option explains itself, the
help does not load the heavy libraries, and the version names what wrote an episode."""

from __future__ import annotations

import subprocess
import sys

import typer
from cli_helpers import run_cli_streams

from pipeline import package_version
from planner.constants import SCHEMA_VERSION

HEAVY = ("torch", "pybullet", "pandas", "rerun", "pyarrow")


def _commands() -> list[tuple[str, object]]:
    from pipeline.cli import _register
    from pipeline.commands.app import app

    _register()
    found = []

    def walk(command, path: str) -> None:  # typer's own click: a group has .commands
        found.append((path, command))
        for name, sub in getattr(command, "commands", {}).items():
            walk(sub, f"{path} {name}")

    walk(typer.main.get_command(app), "pipe")
    return found


def test_every_command_and_option_has_a_help_text():
    commands = _commands()
    assert {"pipe collect", "pipe reproduce", "pipe world run"} <= {path for path, _ in commands}
    missing = [f"{path}: {'the command' if param is None else param.name}"
               for path, command in commands
               for param in [None, *command.params]
               if not (command.help or command.short_help if param is None else getattr(param, "help", None))]
    assert missing == []


def test_the_help_loads_no_heavy_library():
    code = ("import sys; from pipeline.cli import main; sys.argv = ['pipe', '--help']\n"
            "try: main()\nexcept SystemExit: pass\n"
            f"print(sorted(m for m in {HEAVY!r} if m in sys.modules))")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert res.stdout.splitlines()[-1] == "[]"


def test_version_prints_the_package_and_schema_versions(monkeypatch, capsys):
    code, out, err = run_cli_streams(monkeypatch, capsys, "--version")
    assert (code, err) == (0, "")
    assert out == f"mde-pipeline {package_version()} (episode schema version {SCHEMA_VERSION})\n"
    assert package_version() != "unknown"  # the project is installed in its environment

"""Running the `pipe` command as a user would, in a subprocess."""

import subprocess
import sys

import pytest


def pipe(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", "from pipeline.cli import main; main()", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout)


def assert_user_error(res: subprocess.CompletedProcess, *words: str) -> None:
    """Exit code 2, one line on stderr that names the problem, no traceback."""
    assert res.returncode == 2, (res.returncode, res.stdout, res.stderr)
    assert "Traceback" not in res.stderr and "Traceback" not in res.stdout
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, res.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])


def run_cli_streams(monkeypatch, capsys, *args: str) -> tuple[int, str, str]:
    """pipeline.cli.main (the console script's entry) in this process: exit code, stdout and stderr."""
    from pipeline.cli import main

    monkeypatch.setattr(sys, "argv", ["pipe", *args])
    with pytest.raises(SystemExit) as exc:
        main()
    out = capsys.readouterr()
    return int(exc.value.code or 0), out.out, out.err


def run_cli(monkeypatch, capsys, *args: str) -> tuple[int, str]:
    """As run_cli_streams, with stdout and stderr as one text."""
    code, out, err = run_cli_streams(monkeypatch, capsys, *args)
    return code, out + err


def assert_one_line(code: int, text: str, want: int, *words: str) -> str:
    """Exit code `want`, one non-empty line of output naming `words`, no traceback; returns the line."""
    assert code == want, text
    assert "Traceback" not in text
    lines = [x for x in text.splitlines() if x.strip()]
    assert len(lines) == 1, text
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]

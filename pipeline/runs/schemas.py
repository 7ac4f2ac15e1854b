"""Declared schemas of the files a run holds: one manifest line, and run.json.

Every reader (collect's resume, doctor, augment, inspect, view, export) validates through these
models, so they all refuse the same things; `schema_error` turns pydantic's ValidationError into
the one line the CLI prints (file, line, field, fix).

Unknown keys are allowed (the writers record extra facts: stop_reason, skills, source_bag,
salvaged, ...); the keys listed here are required, strictly typed and range-checked.
"""

from __future__ import annotations

import posixpath
from pathlib import Path
from typing import Annotated, Any

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError, ValidationInfo, field_validator

from planner.constants import TASKS
from planner.errors import UserError

EPISODES = "episodes"  # the folder of a run that holds its episode files
MAX_EPISODE = 10**7  # far above any run; bounds ids read from a hand-edited manifest


def _known_task(v: str) -> str:
    if v not in TASKS:
        raise ValueError(f"unknown task; expected one of {', '.join(TASKS)}")
    return v


TaskName = Annotated[str, AfterValidator(_known_task)]


def episode_file(index: int) -> str:
    """The one file name an episode may have, relative to its run: episodes/episode_000003.mcap."""
    return f"{EPISODES}/episode_{index:06d}.mcap"


def check_relative_file(value: str) -> str:
    """A normalised relative POSIX path inside the run's episodes/ folder (no '..', no absolute path)."""
    if ("\\" in value or "\x00" in value or value.startswith("/") or posixpath.normpath(value) != value
            or len(value.split("/")) != 2 or value.split("/")[0] != EPISODES or not value.endswith(".mcap")):
        raise ValueError(f"must be a relative path {EPISODES}/<name>.mcap inside the run")
    return value


class ManifestLine(BaseModel):
    """One line of manifest.jsonl: a finished episode and the file that holds it."""

    model_config = ConfigDict(strict=True, extra="allow")

    episode: int = Field(ge=0, lt=MAX_EPISODE)
    file: str
    task: TaskName
    seed: int = Field(ge=0)
    planner: str = Field(min_length=1)
    n_transitions: int = Field(ge=0)
    plan_found: bool
    goal_reached: bool
    sha256: str = Field(pattern=r"^[0-9a-f]{64}$")

    @field_validator("file")
    @classmethod
    def _inside_run(cls, v: str, info: ValidationInfo) -> str:
        check_relative_file(v)
        episode = info.data.get("episode")  # validated first (declared first); absent when it failed
        if episode is not None and v != episode_file(episode):  # one file per episode
            raise ValueError(f"episode {episode} must be in {episode_file(episode)}, not another episode's file")
        return v



class RunInfo(BaseModel):
    """run.json: what fixes a run's episodes (collect's identity, or an import's source)."""

    model_config = ConfigDict(strict=True, extra="allow")

    schema_version: int
    task: TaskName
    seed: int | None = Field(default=None, ge=0)



class SchemaError(UserError):
    """A file (or one line of it) that its declared schema refuses."""


def schema_error(err: ValidationError, path: Path | str, fix: str, line: int | None = None) -> SchemaError:
    """One line: the file, the line, the first failing field, what was wrong, and the fix."""
    first = err.errors()[0]
    loc = ".".join(str(x) for x in first.get("loc", ())) or "(whole entry)"
    msg = first.get("msg", "invalid").removeprefix("Value error, ")
    where = f"{path} line {line}" if line is not None else str(path)
    got = first.get("input")
    shown = "" if isinstance(got, dict) else f" (got {_short(got)})"
    more = f" and {err.error_count() - 1} more" if err.error_count() > 1 else ""
    return SchemaError(f"{where}: field {loc!r}: {msg}{shown}{more}; {fix}")


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def validate(model: type[BaseModel], data: Any, path: Path | str, fix: str, line: int | None = None) -> BaseModel:
    try:
        return model.model_validate(data)
    except ValidationError as e:
        raise schema_error(e, path, fix, line) from None

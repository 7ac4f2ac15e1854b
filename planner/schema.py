"""The shared pieces of the declared schemas (pydantic v2): field types, the config dataclass, the
request (a config that is a command's door) and the one-line error.

They live in `planner`, not in `pipeline.runs.schemas`, because the planner reads one of the files
itself (an MDE's meta.json, planner/mde_meta.py) and `planner` must never import `pipeline`; the
run-format package builds its schemas from these.
"""

from __future__ import annotations

import dataclasses
import functools
import json
from pathlib import Path
from collections.abc import Callable
from typing import Annotated, Any

from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field, Strict, ValidationError
from pydantic.dataclasses import dataclass as pydantic_dataclass
from pydantic_core import ArgsKwargs

from planner.constants import EXPLORE_RULES, MODELS, SCHEMA_VERSION, SKILLS, TASKS
from planner.errors import UserError

SHA256_PATTERN = r"^[0-9a-f]{64}$"

Finite = Annotated[float, Field(allow_inf_nan=False)]
NonNegative = Annotated[float, Field(allow_inf_nan=False, ge=0)]
Positive = Annotated[float, Field(allow_inf_nan=False, gt=0)]
Count = Annotated[int, Field(ge=0)]
Sha256 = Annotated[str, Field(pattern=SHA256_PATTERN)]


def one_of(names: tuple[str, ...], what: str):
    """A str field restricted to `names`, whose error lists them."""
    def check(v: str) -> str:
        if v not in names:
            raise ValueError(f"unknown {what}; expected one of {', '.join(names)}")
        return v
    return Annotated[str, AfterValidator(check)]


TaskName = one_of(TASKS, "task")
SkillName = one_of(SKILLS, "skill")
ModelName = one_of(MODELS, "model")
ExploreRule = one_of(EXPLORE_RULES, "exploration rule")  # how rounds' exploring episodes trust (planner.mde)


def _this_version(v: int) -> int:
    if v != SCHEMA_VERSION:
        raise ValueError(f"this tool reads schema version {SCHEMA_VERSION}; the file was written by another version")
    return v


# schema_version of every file this project writes: its readers refuse another version's files
ThisVersion = Annotated[int, AfterValidator(_this_version)]


# Config fields (recipes, CLI options): a bool is never a number here, though Python counts it as an
# int (`trials = true` is a mistake), a float is no integer and no string becomes a number.
Int = Annotated[int, Strict()]
Real = Annotated[float, Strict()]  # an int or a float; inf allowed (a time limit may be inf), NaN refused by bounds
Number = Annotated[float, Strict(), Field(allow_inf_nan=False)]  # finite
Bool = Annotated[bool, Strict()]
Str = Annotated[str, Strict()]
Seed = Annotated[Int, Field(ge=0)]  # seeds feed numpy's SeedSequence, which takes no negative entropy
AtLeastOne = Annotated[Int, Field(ge=1)]  # workers, rounds: a count that cannot be none


def comma_separated(value: Any) -> Any:
    """A comma-separated option's parts ("0.5, 1" -> ["0.5", "1"]); any other value as given. Put
    before a tuple field (BeforeValidator) that an option gives as one string."""
    return [x.strip() for x in value.split(",") if x.strip()] if isinstance(value, str) else value


def _number_text(value: Any) -> Any:
    if not isinstance(value, str):
        return value  # left to the field's type
    try:
        return float(value)
    except ValueError:
        raise ValueError(f"{value!r} is not a number") from None


NumberText = Annotated[Number, BeforeValidator(_number_text)]  # finite; in an option's text, a number written out


def config(cls):
    """A frozen config dataclass whose declared fields pydantic checks when it is made, also by
    dataclasses.replace; an unknown key is refused. A refusal is a ValidationError (a ValueError):
    the doors that take configs from users (recipes, CLI options) turn it into one line."""
    return pydantic_dataclass(frozen=True, config=ConfigDict(extra="forbid"))(cls)


def own_error(err: ValidationError) -> UserError | None:
    """The UserError a config's own checks raised (its __post_init__, which pydantic wraps), if that
    is what refused it: such an error names its options and says what to do itself."""
    first = err.errors()[0]
    own = first.get("ctx", {}).get("error")
    return own if not first.get("loc") and isinstance(own, UserError) else None


def option_refusal(err: ValidationError, flags: dict[str, str] | None = None) -> str:
    """A refusal of CLI options in one line, naming the option: the field's `--name`, or what `flags`
    maps the field to (e.g. {"timeout_s": "--timeout"})."""
    own = own_error(err)
    if own is not None:
        return str(own)
    loc, what = first_error(err)
    field = str(loc[0]) if loc else ""
    return f"{(flags or {}).get(field, '--' + field.replace('_', '-'))}: {what}"


def request(cls):
    """A config dataclass that is a command's door: its fields are the command's arguments, and a
    refusal, when it is made or replaced, is a UserError of one line naming the option (`OPTIONS`, a
    ClassVar, maps a field to its option when the option is not --<field>). What its __post_init__
    raises (checks of the file system and of fields together) comes out as raised."""
    cls = config(cls)
    init = cls.__init__
    names = [f.name for f in dataclasses.fields(cls) if f.init]

    @functools.wraps(init)
    def checked_init(self, *args: Any, **kwargs: Any) -> None:
        if len(args) > len(names):
            raise TypeError(f"{cls.__name__} takes {len(names)} arguments, {len(args)} given")
        try:  # by name, so that a refusal of a positional argument names its field too
            init(self, **dict(zip(names, args)), **kwargs)
        except ValidationError as e:
            raise own_error(e) or UserError(option_refusal(e, getattr(cls, "OPTIONS", None))) from None

    cls.__init__ = checked_init
    return cls


class SchemaError(UserError):
    """A file (or one line of it) that its declared schema refuses."""


def first_error(err: ValidationError) -> tuple[tuple, str]:
    """Where the first refusal is (its field's path) and what was wrong, with the value given."""
    first = err.errors()[0]
    msg = first.get("msg", "invalid").removeprefix("Value error, ")
    if first.get("type") in ("extra_forbidden", "unexpected_keyword_argument"):  # a model's, a dataclass's
        msg = "unknown key (misspelt, or not read by this version)"
    got = first.get("input")
    # a whole entry (a model's fields, a dataclass's arguments) is named by the message, not shown
    shown = "" if isinstance(got, (dict, ArgsKwargs)) else f" (got {_short(got)})"
    more = f" and {err.error_count() - 1} more" if err.error_count() > 1 else ""
    return tuple(first.get("loc", ())), f"{msg}{shown}{more}"


def refuses_version(err: ValidationError) -> bool:
    """The first refused field is schema_version: declared first in every schema that has one, it is
    checked before the fields that another version's file may lack."""
    return first_error(err)[0] == ("schema_version",)


def refusal(err: ValidationError, whole: str | None = None) -> str:
    """The first refusal in words: "field 'a.b': what was wrong (got ...)". A refusal of the whole
    entry is named `whole` when given, else it is what was wrong alone."""
    loc, what = first_error(err)
    name = ".".join(str(part) for part in loc if part != "[key]") or whole  # pydantic's mark of a refused dict key
    return f"field {name!r}: {what}" if name else what


def schema_error(err: ValidationError, path: Path | str, fix: str, line: int | None = None) -> SchemaError:
    """One line: the file, the line, the first failing field, what was wrong, and the fix."""
    where = f"{path} line {line}" if line is not None else str(path)
    return SchemaError(f"{where}: {refusal(err, '(whole entry)')}; {fix}")


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def validate(model: type[BaseModel], data: Any, path: Path | str, fix: str, line: int | None = None,
             error: type[UserError] | None = None,
             version_error: Callable[[str], UserError] | None = None) -> BaseModel:
    """`data` checked against `model`; a refusal is one line (raised as `error` when given). With
    `version_error`, a refusal of schema_version is raised as what it makes of that line instead."""
    try:
        return model.model_validate(data)
    except ValidationError as e:
        err = schema_error(e, path, fix, line)
        if version_error is not None and refuses_version(e):
            raise version_error(str(err)) from None
        raise (error(str(err)) if error else err) from None


def read_json_file(path: Path, error: type[UserError], fix: str) -> Any:
    """The JSON content of a regular file; missing, not a file, unreadable, not UTF-8 or not JSON is
    `error` with one line."""
    path = Path(path)
    if not path.is_file():
        raise error(f"{path} not found (or not a regular file); {fix}")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError) as e:  # JSONDecodeError, UnicodeDecodeError: ValueErrors
        raise error(f"{path} is not valid JSON ({type(e).__name__}: {str(e).splitlines()[0][:80]}); {fix}") from None

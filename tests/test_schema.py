"""The shared pieces of every declared schema (planner/schema.py): the field types the file schemas
and configs build on, and the one-line errors every door prints."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Annotated, ClassVar

import pytest
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from planner.constants import SCHEMA_VERSION
from planner.errors import UserError
from planner.schema import (
    AtLeastOne, Bool, Count, ExploreRule, Finite, Int, NonNegative, Number, Positive, Real, SchemaError, Seed,
    Sha256, Str, TaskName, ThisVersion, config, first_error, option_refusal, read_json_file, refusal,
    refuses_version, request, schema_error, validate,
)


class Row(BaseModel):
    model_config = ConfigDict(extra="forbid")
    schema_version: ThisVersion
    finite: Finite = 0.0
    non_negative: NonNegative = 0.0
    positive: Positive = 1.0
    count: Count = 0
    digest: Sha256 = "0" * 64
    task: TaskName = "rod-in-box"


def _refused(**row) -> ValidationError:
    with pytest.raises(ValidationError) as e:
        Row.model_validate({"schema_version": SCHEMA_VERSION, **row})
    return e.value


@pytest.mark.parametrize("row", [
    {"finite": math.inf}, {"finite": math.nan}, {"non_negative": -0.001}, {"non_negative": math.inf},
    {"positive": 0.0}, {"positive": math.inf}, {"count": -1}, {"digest": "0" * 63}, {"digest": "A" * 64},
    {"task": "rod-in-cup"},
])
def test_the_file_field_types_refuse_what_they_say(row):
    assert first_error(_refused(**row))[0] == (next(iter(row)),)


def test_the_file_field_types_take_their_bounds():
    r = Row.model_validate({"schema_version": SCHEMA_VERSION, "finite": -1e300, "non_negative": 0.0,
                            "positive": 1e-300, "count": 0, "digest": "a" * 64, "task": "rod-in-drawer"})
    assert (r.non_negative, r.count, r.task) == (0.0, 0, "rod-in-drawer")


def test_another_schema_version_is_refused_first_and_told_apart():
    for other in (SCHEMA_VERSION - 1, SCHEMA_VERSION + 1):
        err = _refused(schema_version=other, count=-1)
        assert refuses_version(err)
        assert "this tool reads schema version" in first_error(err)[1]
    assert not refuses_version(_refused(count=-1))


def test_first_error_names_the_field_the_value_and_how_many_more():
    loc, what = first_error(_refused(count=-1))
    assert loc == ("count",) and what == "Input should be greater than or equal to 0 (got -1)"
    assert first_error(_refused(count=-1, positive=0.0))[1].endswith(" and 1 more")
    assert first_error(_refused(color="red"))[1] == "unknown key (misspelt, or not read by this version) (got 'red')"
    with pytest.raises(ValidationError) as e:
        Row.model_validate({})
    assert first_error(e.value) == (("schema_version",), "Field required")  # a dict input is not shown


def test_a_long_value_is_cut_in_the_message():
    what = first_error(_refused(task="x" * 100))[1]
    shown = what[what.index("(got ") + 5:-1]
    assert len(shown) == 60 and shown.endswith("...") and shown.startswith("'xxx")
    assert first_error(_refused(task="x" * 58))[1].endswith(f"(got '{'x' * 58}')")  # 60 characters: kept whole
    assert first_error(_refused(task="x" * 59))[1].endswith(f"(got '{'x' * 56}...)")  # 61: cut to 60


def test_refusal_and_schema_error_give_one_line_with_the_file_line_and_fix():
    err = _refused(count=-1)
    assert refusal(err) == "field 'count': Input should be greater than or equal to 0 (got -1)"
    line = str(schema_error(err, "m.jsonl", "fix it", line=3))
    assert line == "m.jsonl line 3: field 'count': Input should be greater than or equal to 0 (got -1); fix it"
    assert str(schema_error(err, Path("r.json"), "fix it")).startswith("r.json: field 'count'")
    with pytest.raises(ValidationError) as whole:
        Row.model_validate([1, 2])
    assert refusal(whole.value, "(whole entry)").startswith("field '(whole entry)': ")
    assert not refusal(whole.value).startswith("field")


class VersionError(UserError):
    pass


def test_validate_raises_the_readers_error_and_its_version_error():
    good = validate(Row, {"schema_version": SCHEMA_VERSION}, "r.json", "fix")
    assert isinstance(good, Row)
    with pytest.raises(SchemaError, match="^r.json: field 'count'"):
        validate(Row, {"schema_version": SCHEMA_VERSION, "count": -1}, "r.json", "fix")
    with pytest.raises(VersionError, match="^r.json line 2: field 'count'"):
        validate(Row, {"schema_version": SCHEMA_VERSION, "count": -1}, "r.json", "fix", 2, error=VersionError)
    with pytest.raises(VersionError, match="^r.json: field 'schema_version'"):
        validate(Row, {"schema_version": SCHEMA_VERSION + 1}, "r.json", "fix", version_error=VersionError)
    with pytest.raises(SchemaError):  # not the version: the version error is not raised
        validate(Row, {"schema_version": SCHEMA_VERSION, "count": -1}, "r.json", "fix", version_error=VersionError)


def test_read_json_file_refuses_in_one_line(tmp_path):
    with pytest.raises(VersionError, match="not found .*; do this"):
        read_json_file(tmp_path / "none.json", VersionError, "do this")
    with pytest.raises(VersionError, match="not found"):
        read_json_file(tmp_path, VersionError, "do this")  # a directory is no file
    bad = tmp_path / "bad.json"
    for text in (b"{", b"\xff\xfe", b"[" * 100_000):
        bad.write_bytes(text)
        with pytest.raises(VersionError, match=r"bad.json is not valid JSON \(\w+"):
            read_json_file(bad, VersionError, "do this")
    bad.write_text('{"a": 1}')
    assert read_json_file(bad, VersionError, "do this") == {"a": 1}


@config
class Settings:
    n: Annotated[Int, Field(ge=1)] = 1
    x: Annotated[Real, Field(gt=0)] = 1.0  # as a time limit: inf allowed, NaN refused by the bound
    y: Number = 0.0
    on: Bool = False
    name: Str = "a"
    seed: Seed = 0
    least: AtLeastOne = 1
    rule: ExploreRule = "widen"


@pytest.mark.parametrize("field, value", [
    ("n", True), ("n", 2.0), ("n", "2"), ("n", 0), ("x", "1.5"), ("x", True), ("x", math.nan), ("y", math.inf),
    ("on", 1), ("on", "true"), ("name", 3), ("seed", -1), ("least", 0), ("rule", "seek"),
])
def test_config_fields_are_strict(field, value):
    with pytest.raises(ValidationError) as e:
        Settings(**{field: value})
    assert first_error(e.value)[0] == (field,)


def test_a_config_is_frozen_checked_on_replace_and_refuses_unknown_keys():
    s = Settings(n=2, x=math.inf)  # a time limit may be inf
    assert (s.n, s.x) == (2, math.inf) and dataclasses.replace(s, n=3).n == 3
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.n = 4
    with pytest.raises(ValidationError):
        dataclasses.replace(s, n=0)
    with pytest.raises(ValidationError) as e:
        Settings(colour=1)
    assert first_error(e.value)[1].startswith("unknown key")


@request
class Asked:
    where: Path
    times: AtLeastOne = 1
    time_limit: Annotated[Number, Field(gt=0)] = 1.0

    OPTIONS: ClassVar[dict[str, str]] = {"where": "--out", "time_limit": "--timeout"}

    def __post_init__(self) -> None:
        if self.where.name == "forbidden":
            raise VersionError(f"{self.where} is forbidden; choose another --out")


def test_a_request_names_the_option_of_a_field_given_by_name_or_position():
    with pytest.raises(UserError) as e:
        Asked(Path("a"), 0)
    assert str(e.value) == "--times: Input should be greater than or equal to 1 (got 0)" and type(e.value) is UserError
    with pytest.raises(UserError, match=r"^--timeout: Input should be greater than 0 \(got 0.0\)$"):
        Asked(where=Path("a"), time_limit=0.0)
    with pytest.raises(UserError, match=r"^--out: Input is not a valid path"):
        Asked(3)
    with pytest.raises(UserError, match=r"^--colour: unknown key"):
        Asked(Path("a"), colour=1)
    with pytest.raises(TypeError):
        Asked(Path("a"), 1, 1.0, 4)  # more positional arguments than fields
    with pytest.raises(TypeError):
        Asked(Path("a"), where=Path("b"))  # one field twice


def test_a_request_keeps_the_error_its_own_checks_raise():
    with pytest.raises(VersionError, match=r"^forbidden is forbidden; choose another --out$"):
        Asked(Path("forbidden"))
    with pytest.raises(VersionError):
        dataclasses.replace(Asked(Path("a")), where=Path("forbidden"))


def test_option_refusal_of_a_config_maps_fields_to_options():
    with pytest.raises(ValidationError) as e:
        dataclasses.replace(Settings(), least=0)
    assert option_refusal(e.value) == "--least: Input should be greater than or equal to 1 (got 0)"
    assert option_refusal(e.value, {"least": "-l"}) == "-l: Input should be greater than or equal to 1 (got 0)"

"""The declared schema of a training table, `DATA/tables/<skill>__<model>.parquet` (pandera).

`pipe augment` writes the tables (pipeline/augment/tables.py) and `pipe train` reads them through
`check_table`, so a table that passed it holds exactly the columns, types and values training assumes:
finite features and non-negative deviations of bounded size, known splits, augmentations and tasks.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pandera.pandas as pa

from pipeline.runs.schemas import SPLITS
from planner.constants import TASKS
from planner.features import feature_names

META_COLUMNS = ("deviation", "wrong", "split", "source_episode", "transition", "augmentation", "task")
AUGMENTATIONS = ("none", "swap", "noise")

# Features and deviations are metres and radians: a value beyond this is a unit mistake or damage,
# and would overflow the training's squares to inf (the scaler and loss square them).
MAX_ABS_VALUE = 1e3
_FINITE = pa.Check(lambda s: bool((np.abs(s.to_numpy(np.float64)) <= MAX_ABS_VALUE).all()),
                   error=f"finite, at most {MAX_ABS_VALUE:g} in size")


def table_columns(skill: str) -> tuple[str, ...]:
    return feature_names(skill) + META_COLUMNS


def table_schema(skill: str) -> pa.DataFrameSchema:
    """Columns in this order and no others, each of its type, no missing values."""
    columns = {name: pa.Column(np.float64, _FINITE) for name in feature_names(skill)}
    columns.update(
        deviation=pa.Column(np.float64, [_FINITE, pa.Check.ge(0.0)]),
        wrong=pa.Column(bool),
        split=pa.Column(str, pa.Check.isin(SPLITS)),
        source_episode=pa.Column(str),
        transition=pa.Column(np.int64, pa.Check.ge(0)),
        augmentation=pa.Column(str, pa.Check.isin(AUGMENTATIONS)),
        task=pa.Column(str, pa.Check.isin(TASKS)),
    )
    return pa.DataFrameSchema(columns, strict=True, ordered=True, coerce=False)


def table_problem(df: pd.DataFrame, skill: str) -> str | None:
    """None if `df` fits the table schema of `skill`, else the first problem in one line."""
    try:
        table_schema(skill).validate(df, lazy=False)
    except (pa.errors.SchemaError, pa.errors.SchemaErrors) as e:
        return " ".join(str(e).split())[:300]
    return None

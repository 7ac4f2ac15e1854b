"""Build the per-(skill, model) training tables and `dataset.json` (the augment stage's output).

Order of operations is the leak guard: split episodes first, then augment the
train split only; val and test rows are the observed transitions, untouched.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline import atomic
from pipeline.atomic import atomic_output
from pipeline.augment.augment import augment_train
from pipeline.augment.config import AugmentConfig
from pipeline.augment.source import (
    DatasetError, EpisodeTransitions, PairRows, collect_rows,
)
from pipeline.augment.splits import SPLITS, episode_splits, extend_split, split_episodes
from pipeline.runs.kinds import pointer
from pipeline.runs.schemas import DATASET_FILE, TABLES_DIR, Dataset, table_file, validate
from pipeline.runs.settings import first_difference
from pipeline.runs.table_schema import AUGMENTATIONS, MAX_ABS_VALUE, table_columns, table_problem
from pipeline.sole_writer import sole_writer
from planner.constants import SCHEMA_VERSION, TEST_FRACTION, VAL_FRACTION
from planner.features import feature_names, features
from planner.pairs import pair_name, split_pair_name
from planner.schema import read_json_file
from planner.state import layout


def rows_to_frame(rows: PairRows, skill: str, split: np.ndarray) -> pd.DataFrame:
    feats = features(rows.states, rows.params)
    fits = np.all(np.abs(feats) <= MAX_ABS_VALUE, axis=1) & (np.abs(rows.deviation) <= MAX_ABS_VALUE)
    if not np.all(fits):  # NaN fails the comparison too
        bad = rows.episode[~fits][0]
        raise DatasetError(f"episode {bad}: non-finite features or deviations, or beyond {MAX_ABS_VALUE:g} "
                           f"(metres and radians expected); fix or drop that episode")
    data: dict[str, object] = {name: feats[:, i] for i, name in enumerate(feature_names(skill))}
    data.update(
        deviation=rows.deviation.astype(np.float64),
        wrong=rows.wrong.astype(bool),
        split=split.astype(str),
        source_episode=rows.episode.astype(str),
        transition=rows.transition.astype(np.int64),
        augmentation=rows.augmentation.astype(str),
        task=rows.task.astype(str),
    )
    return pd.DataFrame(data, columns=list(table_columns(skill)))


def frame_hash(df: pd.DataFrame) -> str:
    """sha256 of a table's content (names, dtypes kinds and values), independent of the parquet writer."""
    h = hashlib.sha256()
    for col in df.columns:
        h.update(col.encode() + b"\0")
        values = df[col].to_numpy()
        if values.dtype.kind in "fiu":
            h.update(values.dtype.str.encode() + np.ascontiguousarray(values).tobytes())
        else:
            h.update(b"str" + "\0".join(map(str, values)).encode())
        h.update(b"\1")
    return h.hexdigest()


def write_parquet(df: pd.DataFrame, path: Path) -> None:
    with atomic_output(Path(path)) as f:
        df.to_parquet(f, index=False)


def write_json(obj: dict, path: Path) -> None:
    atomic.write_json(Path(path), obj)


def pair_table(rows: PairRows, skill: str, model: str, split_of: dict[str, str], config: AugmentConfig) -> pd.DataFrame:
    """The finished table of one pair: augmented train rows, then val, then test."""
    split = np.array([split_of[e] for e in rows.episode], dtype=object)
    parts = []
    for name in SPLITS:
        part = rows.take(split == name)
        if name == "train":
            part = augment_train(part, skill, model, config)
        parts.append(rows_to_frame(part, skill, np.full(len(part), name, dtype=object)))
    return pd.concat(parts, ignore_index=True)


def _counts(df: pd.DataFrame) -> dict:
    by_split = {s: int((df["split"] == s).sum()) for s in SPLITS}
    train = df[df["split"] == "train"]
    by_aug = {a: int((train["augmentation"] == a).sum()) for a in AUGMENTATIONS}
    observed = df[df["augmentation"] == "none"]
    return {
        "rows": by_split,
        "train_by_augmentation": by_aug,
        "transitions": {s: int((observed["split"] == s).sum()) for s in SPLITS},
        "episodes": {s: int(observed.loc[observed["split"] == s, "source_episode"].nunique()) for s in SPLITS},
    }


def build_tables(
    sources: Iterable[EpisodeTransitions],
    out_dir: str | os.PathLike,
    config: AugmentConfig,
    pinned: Mapping[str, str] | None = None,
) -> dict:
    """Split, augment and write `out_dir/tables/<skill>__<model>.parquet` and `out_dir/dataset.json`.
    Returns the dataset.json content. `pinned` (episode id -> split) keeps earlier episodes' splits
    (collection rounds: pipeline.augment.splits.extend_split)."""
    with sole_writer(Path(out_dir)):  # one run writes a table directory at a time
        return _build_tables(sources, Path(out_dir), config, pinned)


def _build_tables(sources: Iterable[EpisodeTransitions], out: Path, config: AugmentConfig,
                  pinned: Mapping[str, str] | None) -> dict:
    seed = config.seed
    rows, tasks = collect_rows(sources, config.deviation)
    with_rows = {e for r in rows.values() for e in r.episode}
    empty = sorted(set(tasks) - with_rows)  # e.g. no plan found: nothing to learn from
    episodes = {e: tasks[e] for e in sorted(with_rows)}
    split = split_episodes(episodes, seed) if pinned is None else extend_split(pinned, episodes, seed)
    split_of = split.of()
    params = {
        **config.as_dict(),
        "test_fraction": TEST_FRACTION,
        "val_fraction": VAL_FRACTION,
        "split_by": "episode, stratified by task",
        "augmented_splits": ["train"],
    }
    episode_tasks = {e: tasks[e] for e in sorted(tasks)}
    _refuse_another_dataset(out, params, episode_tasks)

    pairs: dict[str, dict] = {}
    for (skill, model), r in rows.items():
        df = pair_table(r, skill, model, split_of, config)
        name = pair_name(skill, model)
        rel = table_file(name)
        write_parquet(df, out / rel)
        pairs[name] = {
            "skill": skill,
            "model": model,
            "file": rel,
            "tasks": sorted(set(df["task"])),
            "features": list(feature_names(skill)),
            "deviation": config.deviation,
            **_counts(df),
            "sha256": frame_hash(df),
        }
    dataset = {
        "schema_version": SCHEMA_VERSION,
        "state_layout": layout(),
        "parameters": params,
        "splits": split.as_dict(),
        "episode_tasks": episode_tasks,
        "empty_episodes": empty,
        "pairs": pairs,
    }
    dataset["content_hash"] = dataset_hash(dataset)
    write_json(dataset, out / DATASET_FILE)  # after the tables: it is what readers trust
    _remove_stale_tables(out / TABLES_DIR, keep=set(pairs))
    return dataset


def _refuse_another_dataset(out: Path, params: dict, episode_tasks: dict[str, str]) -> None:
    """One directory holds one dataset, as one MDE directory holds one training: a build from other
    episodes or with other settings would replace the tables MDEs may have been trained on. The same
    build again (a resume) rewrites them identically; a dataset.json that does not read is replaced."""
    if not (out / DATASET_FILE).is_file():
        return
    try:
        old = read_dataset(out)
    except DatasetError:
        return
    params = json.loads(json.dumps(params))  # as the file holds them: lists, not tuples
    afresh = f"choose another --out, or delete {out / DATASET_FILE} to build afresh"
    if (key := first_difference(old["parameters"], params)) is not None:  # its parameters are flat
        raise DatasetError(f"{out} holds a dataset built with {key}={old['parameters'].get(key)!r}, not "
                           f"{params.get(key)!r}; {afresh}")
    if old["episode_tasks"] != episode_tasks:
        gone = len(set(old["episode_tasks"]) - set(episode_tasks))
        new = len(set(episode_tasks) - set(old["episode_tasks"]))
        what = ", ".join(w for n, w in ((gone, f"{gone} of its episodes not among these"), (new, f"{new} new")) if n)
        raise DatasetError(f"{out} holds a dataset of other episodes ({len(old['episode_tasks'])} there, "
                           f"{len(episode_tasks)} here: {what or 'of other tasks'}); {afresh}")


def _remove_stale_tables(tables: Path, keep: set[str]) -> None:
    """Drop pair tables of an earlier build into the same dir, so the dir matches dataset.json."""
    for p in tables.glob("*__*.parquet"):
        try:
            split_pair_name(p.stem)
        except ValueError:
            continue  # not ours
        if p.stem not in keep:
            p.unlink(missing_ok=True)


def dataset_hash(dataset: Mapping) -> str:
    """sha256 of everything dataset.json records but this hash: its splits, parameters and the pair
    tables' hashes, so neither a table nor the record of who is in which split can change unnoticed."""
    rest = {k: v for k, v in dataset.items() if k != "content_hash"}
    return hashlib.sha256(json.dumps(rest, sort_keys=True).encode()).hexdigest()


def read_dataset(data_dir: str | os.PathLike) -> dict:
    """dataset.json checked against its schema (pipeline/runs/schemas.py::Dataset)."""
    path = Path(data_dir) / DATASET_FILE
    rebuild = "rebuild it with `pipe augment`"
    if not path.exists():
        raise DatasetError(f"{path} not found; run `pipe augment` to build the dataset first"
                           f"{pointer(Path(data_dir), 'dataset')}")
    dataset = read_json_file(path, DatasetError, rebuild)
    if not isinstance(dataset, dict):
        raise DatasetError(f"{path} is not a JSON object; {rebuild}")
    validate(Dataset, dataset, path, rebuild, error=DatasetError)
    if dataset_hash(dataset) != dataset["content_hash"]:
        raise DatasetError(f"{path} was changed after `pipe augment` wrote it (its content_hash differs); {rebuild}")
    return dataset


def load_table(data_dir: str | os.PathLike, name: str, dataset: dict | None = None) -> pd.DataFrame:
    """Read one pair's table and check it against the hash recorded in dataset.json."""
    dataset = dataset or read_dataset(data_dir)
    entry = dataset["pairs"].get(name)
    if entry is None:
        raise DatasetError(f"pair {name} is not in {Path(data_dir) / DATASET_FILE}")
    path = Path(data_dir) / entry["file"]  # tables/<name>.parquet: the schema allows no other path
    if path.is_symlink() or not path.is_file():
        raise DatasetError(f"{path} is missing or not a regular file; rebuild with `pipe augment`")
    try:
        df = pd.read_parquet(path)
    except (OSError, ValueError) as e:  # pyarrow's ArrowInvalid is a ValueError
        raise DatasetError(f"{path} is not a readable parquet table ({type(e).__name__}); "
                           f"rebuild with `pipe augment`") from None
    if frame_hash(df) != entry["sha256"]:
        raise DatasetError(f"{path} does not match the hash in {DATASET_FILE}; rebuild with `pipe augment`")
    problem = table_problem(df, entry["skill"])
    if problem:
        raise DatasetError(f"{path} does not fit the table schema ({problem}); rebuild with `pipe augment`")
    if sorted(set(df["task"])) != entry["tasks"]:  # per-task training picks its rows by these
        raise DatasetError(f"{path} holds rows of {sorted(set(df['task']))}, {DATASET_FILE} says {entry['tasks']}; "
                           f"rebuild with `pipe augment`")
    split_of = episode_splits(dataset["splits"])
    moved = df["split"].to_numpy() != df["source_episode"].map(split_of).to_numpy()
    if moved.any():  # a row in another split than its episode's would leak between train and test
        row = df[moved].iloc[0]
        raise DatasetError(f"{path} has a {row['split']} row of episode {row['source_episode']}, which "
                           f"{DATASET_FILE} puts in {split_of.get(row['source_episode'], 'no split')}; "
                           f"rebuild with `pipe augment`")
    return df

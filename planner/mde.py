"""MDE inference for the planner: numpy only, no torch in the hot path.

An MDE directory (`MDES/<skill>__<model>/`, written by `pipe train`) holds
`weights.safetensors` (tensor-only, never a pickle) and `meta.json` (features,
scalers, architecture, tasks). Loading converts the weights to float64 numpy
arrays; `predict` is then a few matrix products.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from planner.constants import TASK_MODELS, TASK_SKILLS, TASKS
from planner.digest import sha256_file
from planner.errors import UserError
from planner.features import features
from planner.mde_meta import MDEMeta
from planner.pairs import pair_name
from planner.schema import read_json_file, validate

META_FILE = "meta.json"
WEIGHTS_FILE = "weights.safetensors"  # best checkpoint (early stopping)
LAST_FILE = "last.safetensors"
META_KIND = "mde"


class MDELoadError(UserError):
    """An MDE file or directory cannot be used; the message says which and what to do."""


def _regular(path: Path, error: type[MDELoadError]) -> None:
    """An MDE's files are regular files of its own directory: a link could lead anywhere."""
    if path.is_symlink():
        raise error(f"{path} is a symbolic link; an MDE's files must be regular files in its directory "
                    f"(copy the file itself, or retrain with `pipe train`)")


def read_meta(mde_dir: str | os.PathLike) -> dict:
    """Read `meta.json` of one MDE dir and check it against its schema (planner/mde_meta.py)."""
    path = Path(mde_dir) / META_FILE
    _regular(path, MDELoadError)
    meta = read_json_file(path, MDELoadError, "retrain with `pipe train`")
    if not isinstance(meta, dict):
        raise MDELoadError(f"{path} is not a JSON object; retrain with `pipe train`")
    validate(MDEMeta, meta, path, "retrain with `pipe train`", error=MDELoadError)
    return meta


def load_tensors(path: str | os.PathLike, error: type[MDELoadError] = MDELoadError) -> dict[str, np.ndarray]:
    """Tensors of a safetensors file as numpy arrays; anything else (a pickle, a zip) is refused unread."""
    from safetensors import SafetensorError
    from safetensors.numpy import load_file

    path = Path(path)
    if not path.is_file():
        raise error(f"{path} not found; train this MDE with `pipe train`")
    try:
        return load_file(str(path))
    except (SafetensorError, ValueError, OSError) as e:
        raise error(
            f"{path} is not a safetensors file ({e}); refusing to load it (pickled checkpoints can run code); "
            "retrain with `pipe train`"
        ) from None


def load_checked(mde_dir: Path, weights: str, error: type[MDELoadError] = MDELoadError) -> tuple[dict, dict[str, np.ndarray]]:
    """An MDE's checked meta.json and its weights, verified against the sha256 the meta records."""
    meta = read_meta(mde_dir)
    return meta, checked_tensors(mde_dir, meta, weights, error)


def checked_tensors(mde_dir: Path, meta: dict, weights: str, error: type[MDELoadError] = MDELoadError) -> dict[str, np.ndarray]:
    """The tensors of one of an MDE's weights files, verified against the sha256 its `meta` (as
    `read_meta` returned it) records."""
    path = Path(mde_dir) / weights
    _regular(path, error)
    if not path.is_file():
        raise error(f"{path} not found; train this MDE with `pipe train`")
    # the digest is checked before the file is parsed: only the bytes training wrote are ever read
    recorded = meta["weights"]["sha256"].get(weights)
    if recorded is None:
        raise error(f"{Path(mde_dir) / META_FILE} records no sha256 for {weights}; retrain with `pipe train`")
    if recorded != sha256_file(path):
        raise error(f"{path} does not match the sha256 in {META_FILE}; retrain with `pipe train`")
    tensors = load_tensors(path, error)
    wrong = {k: str(v.dtype) for k, v in tensors.items() if v.dtype != np.float32}
    if wrong:
        raise error(f"{path}: tensors must be float32 as `pipe train` writes them, got {wrong}; retrain with `pipe train`")
    return tensors


def layers_from_tensors(tensors: Mapping[str, np.ndarray], in_dim: int, hidden: int, n_layers: int, where: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """(W^T, b) float64 per Linear layer, checking names and shapes of `make_mlp`'s state dict."""
    dims = [in_dim] + [hidden] * n_layers + [1]
    keys = [(f"{2 * i}.weight", f"{2 * i}.bias") for i in range(n_layers + 1)]
    expected = {k for pair in keys for k in pair}
    if set(tensors) != expected:
        raise MDELoadError(f"{where}: tensors {sorted(tensors)} do not match an MLP with {n_layers} hidden layers; "
                           f"retrain with `pipe train`")
    layers = []
    for i, (wk, bk) in enumerate(keys):
        w = np.asarray(tensors[wk], dtype=np.float64)
        b = np.asarray(tensors[bk], dtype=np.float64)
        if w.shape != (dims[i + 1], dims[i]) or b.shape != (dims[i + 1],):
            raise MDELoadError(f"{where}: layer {wk} has shape {w.shape}, expected {(dims[i + 1], dims[i])}; "
                               f"retrain with `pipe train`")
        if not (np.all(np.isfinite(w)) and np.all(np.isfinite(b))):
            raise MDELoadError(f"{where}: layer {wk} has non-finite weights; retrain with `pipe train`")
        layers.append((np.ascontiguousarray(w.T), b))
    return layers


@dataclass
class MDE:
    """One trained deviation estimator: features (N, F) -> predicted deviation (N,) in metres."""

    skill: str
    model: str
    tasks: tuple[str, ...]
    feature_names: tuple[str, ...]
    x_mean: np.ndarray
    x_std: np.ndarray
    y_mean: float
    y_std: float
    layers: list[tuple[np.ndarray, np.ndarray]]  # (W^T (in, out), b (out,)), float64
    meta: dict = field(default_factory=dict, repr=False)

    @classmethod
    def load(cls, mde_dir: str | os.PathLike, weights: str = WEIGHTS_FILE) -> "MDE":
        return cls.from_meta(Path(mde_dir), read_meta(mde_dir), weights)

    @classmethod
    def from_meta(cls, mde_dir: Path, meta: dict, weights: str = WEIGHTS_FILE) -> "MDE":
        """The MDE of `mde_dir`, whose meta.json `read_meta` has already checked."""
        wpath = mde_dir / weights
        tensors = checked_tensors(mde_dir, meta, weights)
        arch = meta["architecture"]
        layers = layers_from_tensors(tensors, int(arch["in_dim"]), int(arch["hidden"]), int(arch["layers"]), str(wpath))
        sc = meta["scaler"]
        x_std = np.asarray(sc["features"]["std"], dtype=np.float64)
        y_std = float(sc["target"]["std"][0])
        return cls(
            skill=meta["skill"],
            model=meta["model"],
            tasks=tuple(meta["tasks"]),
            feature_names=tuple(meta["feature_names"]),
            x_mean=np.asarray(sc["features"]["mean"], dtype=np.float64),
            x_std=x_std,
            y_mean=float(sc["target"]["mean"][0]),
            y_std=y_std,
            layers=layers,
            meta=meta,
        )

    def __post_init__(self) -> None:
        self._inv_std = 1.0 / np.asarray(self.x_std, dtype=np.float64)

    def predict(self, feats: np.ndarray) -> np.ndarray:
        """Predicted deviation in metres for features (N, F) (a single (F,) row gives shape (1,))."""
        x = np.asarray(feats, dtype=np.float64)
        if x.ndim == 1:
            x = x[None, :]
        if x.ndim != 2 or x.shape[1] != self.x_mean.shape[0]:
            raise ValueError(f"{pair_name(self.skill, self.model)} MDE expects features (N, {self.x_mean.shape[0]}), got {x.shape}")
        h = (x - self.x_mean) * self._inv_std
        last = len(self.layers) - 1
        for i, (wt, b) in enumerate(self.layers):
            h = h @ wt
            h += b
            if i < last:
                np.maximum(h, 0.0, out=h)
        return h[:, 0] * self.y_std + self.y_mean


def _inside(root: Path) -> None:
    """The directories of an MDE set lie inside it: a link could lead anywhere."""
    for p in root.iterdir():
        if p.is_symlink() and p.is_dir():
            raise MDELoadError(f"{p} is a symbolic link to {p.resolve()}; the directories of an MDE set "
                               f"must lie inside it (copy the directory, or retrain with `pipe train`)")


def per_task_sets(mdes_dir: str | os.PathLike) -> list[str]:
    """The tasks with a `<task>/` set of their own under an MDE directory (`pipe train --per-task`), in
    TASKS order; none for pooled MDEs. A task folder without any MDE in it is not a set (a stray
    empty folder does not hide the pooled MDEs beside it)."""
    return [t for t in TASKS if any((Path(mdes_dir) / t).glob(f"*/{META_FILE}"))]


def _sets_below(root: Path) -> str:
    """Where MDE directories lie under `root` (a reproduction's OUT/mdes, its rounds' OUT/ROUND_k/mdes; the
    first four), as the end of a refusal of `root`; "" when none does."""
    found = sorted({m.parent.parent for pattern in ("*", "*/*") for m in root.glob(f"{pattern}/*__*/{META_FILE}")})
    return f"; its MDE directories: {', '.join(map(str, found[:4]))}" if found else ""


def task_mdes_dir(mdes_dir: str | os.PathLike, task: str) -> Path:
    """The directory of `task`'s MDEs in an MDE set written by `pipe train`: `<mdes_dir>/<task>/` when it
    trained one set per task (`per_task`), else `mdes_dir` itself, whose MDEs pool every task."""
    root = Path(mdes_dir)
    if not root.is_dir():
        what = "is a file, not an MDE directory" if root.exists() else "not found"
        raise MDELoadError(f"MDE directory {root} {what}; run `pipe train` or pass the right --mdes dir")
    _inside(root)
    per_task = per_task_sets(root)
    if not per_task:
        return root
    if any(root.glob(f"*__*/{META_FILE}")):  # pipe train writes one layout or the other, never both
        raise MDELoadError(f"{root} holds pooled MDEs and MDEs per task ({', '.join(per_task)}/) side by side; "
                           f"keep one set (move the other away) or pass the right --mdes dir")
    if task not in per_task:
        raise MDELoadError(f"{root} holds MDEs trained per task for {', '.join(per_task)} only, not {task}; "
                           f"train with {task} episodes or use another MDE dir")
    _inside(root / task)
    return root / task


@dataclass
class MDESet:
    """The MDEs the planner uses for one task, with that task's dmax per skill."""

    task: str
    mdes: dict[tuple[str, str], MDE]
    dmax: dict[tuple[str, str], float]  # per (skill, model); pairs without an MDE are absent
    # trusted only at or above this (collection's boundary exploration, `near_boundary`); else none
    floor: dict[tuple[str, str], float] = field(default_factory=dict)
    # every pair directory's checked meta.json, by directory name, those of pairs the task skips among
    # them: what an evaluation records and reports of the set, read once by `load`
    metas: dict[str, dict] = field(default_factory=dict, repr=False)

    @classmethod
    def load(cls, mdes_dir: str | os.PathLike, task: str, dmax: Mapping[str, float] | None = None, *,
             complete: bool = True) -> "MDESet":
        """Load every `<skill>__<model>/` MDE of `task` under `mdes_dir` (or its `<task>/`, see
        `task_mdes_dir`) for planning `task`.

        With `complete` (planning with ours/one-queue), every (skill, model) pair the task plans
        with (TASK_SKILLS x TASK_MODELS, the pairs `pipe train` writes for it) must have an MDE:
        a missing one would make that precondition hold everywhere. Viewers pass complete=False.

        MDEs for a skill/model the task uses must have been trained on that task's
        data; MDEs for skills/models the task never uses are skipped. Each pair's dmax
        is the one its meta.json records for the task (chosen by `pipe train`; the schema
        requires one per task); `dmax` overrides it, keyed by skill or `<skill>__<model>`.
        """
        if task not in TASKS:
            raise MDELoadError(f"unknown task {task!r}; expected one of {', '.join(TASKS)}")
        root = task_mdes_dir(mdes_dir, task)
        dirs = sorted(p for p in root.iterdir() if p.is_dir() and (p / META_FILE).is_file())
        if not dirs:
            raise MDELoadError(f"no MDEs (<skill>__<model>/{META_FILE}) in {root}; run `pipe train` first"
                               f"{_sets_below(root)}")
        mdes: dict[tuple[str, str], MDE] = {}
        metas: dict[str, dict] = {}
        for d in dirs:
            meta = metas[d.name] = read_meta(d)
            skill, model = meta["skill"], meta["model"]
            if d.name != pair_name(skill, model):
                raise MDELoadError(f"{d}: meta.json is for {pair_name(skill, model)}, not {d.name}; rename or retrain")
            if task not in meta["tasks"]:
                if skill in TASK_SKILLS[task] and model in TASK_MODELS[task]:
                    raise MDELoadError(
                        f"{d} was trained on {', '.join(meta['tasks'])} data only, not {task}; "
                        f"train it with {task} episodes or use another MDE dir"
                    )
                continue  # an MDE of a skill/model this task never uses
            mdes[(skill, model)] = MDE.from_meta(d, meta)
        if not mdes:
            raise MDELoadError(f"none of the MDEs in {root} covers task {task}; train with {task} episodes")
        missing = [pair_name(s, m) for s in TASK_SKILLS[task] for m in TASK_MODELS[task] if (s, m) not in mdes]
        if complete and missing:
            raise MDELoadError(f"{root} has no usable MDE for {', '.join(missing)} (no {META_FILE} there), which "
                               f"{task} plans with; train them with `pipe train` (without --pairs) or give "
                               f"another MDE dir")
        overrides = dict(dmax or {})
        table = {}
        for (skill, model), mde in mdes.items():
            key = pair_name(skill, model)
            if key in overrides:
                table[(skill, model)] = float(overrides[key])
            elif skill in overrides:
                table[(skill, model)] = float(overrides[skill])
            else:  # chosen by `pipe train` (data or Table 5); its meta has one for each of its tasks
                table[(skill, model)] = float(mde.meta["dmax"][task])
        return cls(task=task, mdes=mdes, dmax=table, metas=metas)

    def __contains__(self, pair: tuple[str, str]) -> bool:
        return pair in self.mdes

    def widened(self, band: float) -> "MDESet":
        """The same MDEs trusting a model up to (1 + band) x dmax: collection's exploration, which sends
        transitions just past each precondition's boundary, where the MDE is least sure, so that
        executing them tells which side of the boundary is right."""
        if not (np.isfinite(band) and band >= 0):
            raise ValueError(f"exploration band must be a finite number >= 0, got {band!r}")
        # by band x |dmax|: a dmax chosen below every validation row may be <= 0
        return replace(self, dmax={k: v + band * abs(v) for k, v in self.dmax.items()}, floor={})

    def exploring(self, rule: str, band: float) -> "MDESet":
        """The MDEs an exploring episode plans with (planner.constants.EXPLORE_RULES)."""
        return self.near_boundary(band) if rule == "boundary" else self.widened(band)

    def near_boundary(self, band: float) -> "MDESet":
        """The same MDEs trusting a model only where they predict within a band around dmax,
        [(1 - band) dmax, (1 + band) dmax): collection's exploration that seeks the boundary. The
        transitions a model is sure of fall to the slower models, so the fast queues can only plan
        through the uncertain ones, and the plan found first executes them."""
        wide = self.widened(band)
        wide.floor = {k: max(0.0, v - band * abs(v)) for k, v in self.dmax.items()}
        return wide

    def get(self, skill: str, model: str) -> MDE | None:
        return self.mdes.get((skill, model))

    def predict(self, skill: str, model: str, states: np.ndarray, params: np.ndarray) -> np.ndarray | None:
        """Predicted deviations (N,) in metres, or None when there is no MDE for the pair."""
        mde = self.mdes.get((skill, model))
        return None if mde is None else mde.predict(features(states, params))

    def precondition(self, skill: str, model: str, states: np.ndarray, params: np.ndarray) -> np.ndarray:
        """MDE(s, a) < dmax per row (N,) bool (and >= its floor, if any); all True when the pair has no
        MDE (as in the original)."""
        mde = self.mdes.get((skill, model))
        if mde is None:
            return np.ones(np.atleast_2d(np.asarray(states)).shape[0], dtype=bool)
        pred = mde.predict(features(states, params))
        ok = pred < self.dmax[(skill, model)]
        if (skill, model) in self.floor:
            ok &= pred >= self.floor[(skill, model)]
        return ok


@dataclass(frozen=True)
class Committee:
    """Several MDE sets of one task, trained on the same episodes with different seeds, trusting a
    model only where they disagree on its precondition (some hold, some not): collection's
    exploration by query-by-committee. Where the members agree the data already decides; where they
    disagree the few training rows leave the boundary open, so the fast queues plan only through those
    transitions, and executing them labels that region for every model. Each member keeps its own
    dmax (chosen by its own training). A pair without an MDE is trusted everywhere, as in MDESet."""

    members: tuple[MDESet, ...]

    def __post_init__(self) -> None:
        if len(self.members) < 2:
            raise ValueError(f"a committee needs at least 2 MDE sets, got {len(self.members)}")
        if len({m.task for m in self.members}) != 1:
            raise ValueError(f"a committee's MDE sets plan one task, got {sorted({m.task for m in self.members})}")

    def precondition(self, skill: str, model: str, states: np.ndarray, params: np.ndarray) -> np.ndarray:
        if any((skill, model) not in m for m in self.members):
            return np.ones(np.atleast_2d(np.asarray(states)).shape[0], dtype=bool)
        votes = np.stack([m.precondition(skill, model, states, params) for m in self.members])
        return votes.any(axis=0) & ~votes.all(axis=0)

"""Train one MDE per (skill, model) table, or per task, skill and model: standardise, Adam, asymmetric
loss, early stopping.

Determinism: every pair trains under its own seed derived from (seed, pair name),
inside a context that fixes torch's global RNG, deterministic algorithms and one
thread, and restores them afterwards. Same data + same seed -> bit-identical
weights, whether one pair or all are trained.
"""

from __future__ import annotations

import math
import os
import time
import zlib
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from pipeline.augment.tables import DatasetError, load_table, read_dataset, write_json
from pipeline.runs.schemas import METRICS_FILE
from pipeline.runs.settings import first_difference
from pipeline.sole_writer import sole_writer
from pipeline.train.config import TrainConfig, TrainError
from pipeline.train.dmax import dmax_per_task, trusted_nowhere
from pipeline.train.io import LAST_FILE, WEIGHTS_FILE, save_weights, write_meta
from pipeline.train.loss import asymmetric_loss, error_metrics
from pipeline.train.model import Scaler, make_mlp
from pipeline.train.plots import plot_learning_curve
from planner.constants import DMAX, EARLY_STOP_FRACTION, SCHEMA_VERSION, TASKS
from planner.digest import sha256_file
from planner.features import feature_names
from planner.mde import META_FILE, META_KIND, MDELoadError, per_task_sets, read_meta
from planner.pairs import pair_name, split_pair_name
from planner.state import layout

PLOTS_DIR = "plots"


def early_stop_rows(n_train: int, seed: int) -> np.ndarray:
    """Mask of the augmented train rows held out for early stopping: EARLY_STOP_FRACTION of them at
    random (at least one, never all), drawn from the pair's seed."""
    n_stop = min(max(1, round(EARLY_STOP_FRACTION * n_train)), n_train - 1)
    mask = np.zeros(n_train, dtype=bool)
    if n_stop > 0:
        mask[np.random.default_rng(seed).choice(n_train, size=n_stop, replace=False)] = True
    return mask


@dataclass
class FitResult:
    best_state: dict[str, torch.Tensor]
    last_state: dict[str, torch.Tensor]
    train_loss: list[float]
    val_loss: list[float]
    best_epoch: int  # 1-based; with no val rows, the last epoch
    epochs_run: int
    stopped_early: bool
    x_scaler: Scaler
    y_scaler: Scaler
    warnings: list[str] = field(default_factory=list)


@contextmanager
def deterministic_torch(seed: int) -> Iterator[None]:
    """Seeded, single-threaded, deterministic torch for the block; global settings restored after."""
    threads = torch.get_num_threads()
    det = torch.are_deterministic_algorithms_enabled()
    warn_only = torch.is_deterministic_algorithms_warn_only_enabled()
    with torch.random.fork_rng(devices=[]):
        torch.set_num_threads(1)
        torch.use_deterministic_algorithms(True)
        torch.manual_seed(seed)
        try:
            yield
        finally:
            torch.use_deterministic_algorithms(det, warn_only=warn_only)
            torch.set_num_threads(threads)


def _clone(net: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in net.state_dict().items()}


def fit(x_train: np.ndarray, y_train: np.ndarray, x_val: np.ndarray, y_val: np.ndarray, config: TrainConfig) -> FitResult:
    """Train an MLP on raw features/targets; scalers are fitted on the train arrays only."""
    if len(x_train) == 0:
        raise TrainError("no training rows")
    x_scaler, y_scaler = Scaler.fit(x_train), Scaler.fit(np.asarray(y_train).reshape(-1, 1))
    warnings = []
    with deterministic_torch(config.seed):
        xt = torch.as_tensor(x_scaler.transform(x_train), dtype=torch.float32)
        yt = torch.as_tensor(y_scaler.transform(np.asarray(y_train).reshape(-1, 1)).reshape(-1), dtype=torch.float32)
        has_val = len(x_val) > 0
        if has_val:
            xv = torch.as_tensor(x_scaler.transform(x_val), dtype=torch.float32)
            yv = torch.as_tensor(y_scaler.transform(np.asarray(y_val).reshape(-1, 1)).reshape(-1), dtype=torch.float32)
        else:
            warnings.append("no validation rows: trained for max_epochs without early stopping")
        net = make_mlp(xt.shape[1], config.hidden, config.layers)
        opt = torch.optim.Adam(net.parameters(), lr=config.lr, weight_decay=config.weight_decay)
        gen = torch.Generator().manual_seed(config.seed)
        n, bs = xt.shape[0], config.batch_size
        train_hist: list[float] = []
        val_hist: list[float] = []
        best_val, best_epoch, best_state, since = math.inf, 0, _clone(net), 0
        stopped = False
        for epoch in range(1, config.max_epochs + 1):
            net.train()
            perm = torch.randperm(n, generator=gen)
            total = torch.zeros(())
            for start in range(0, n, bs):
                idx = perm[start : start + bs]
                opt.zero_grad(set_to_none=True)
                loss = asymmetric_loss(net(xt[idx]), yt[idx], config.c1, config.c2)
                loss.backward()
                opt.step()
                total += loss.detach() * idx.shape[0]
            train_hist.append(float(total) / n)
            if not has_val:
                continue
            net.eval()
            with torch.no_grad():
                v = float(asymmetric_loss(net(xv), yv, config.c1, config.c2))
            val_hist.append(v)
            if v < best_val - config.min_delta:
                best_val, best_epoch, best_state, since = v, epoch, _clone(net), 0
            else:
                since += 1
                if since >= config.patience:
                    stopped = True
                    break
        last_state = _clone(net)
        if not has_val:
            best_epoch, best_state = len(train_hist), last_state
    return FitResult(
        best_state, last_state, train_hist, val_hist, best_epoch, len(train_hist), stopped, x_scaler, y_scaler, warnings
    )


def predict_state(state: dict[str, torch.Tensor], config: TrainConfig, x_scaler: Scaler, y_scaler: Scaler, x: np.ndarray) -> np.ndarray:
    """Predictions in metres of a state dict (run in float64, as the planner's numpy inference does)."""
    net = make_mlp(x.shape[1], config.hidden, config.layers).double()
    net.load_state_dict({k: v.double() for k, v in state.items()})
    with torch.no_grad():
        z = net(torch.as_tensor(x_scaler.transform(x), dtype=torch.float64)).reshape(-1).numpy()
    return y_scaler.inverse(z.reshape(-1, 1)).reshape(-1)


def pair_seed(seed: int, name: str) -> int:
    """Training seed of one pair: independent of which other pairs are trained."""
    return int(np.random.SeedSequence([int(seed), zlib.crc32(name.encode())]).generate_state(1)[0])


def row_dmax(tasks: Iterable[str], skill: str) -> np.ndarray:
    return np.array([DMAX.get(t, {}).get(skill, np.nan) for t in tasks], dtype=np.float64)


@dataclass
class PairResult:
    fit: FitResult
    metrics: dict
    tasks: list[str]
    dmax: dict[str, float] = field(default_factory=dict)
    dmax_source: dict[str, str] = field(default_factory=dict)


def precondition_rates(pred: np.ndarray, wrong: np.ndarray, dmax: np.ndarray) -> dict:
    """On held-out rows: how often the precondition trusted a model that was wrong, and how often it
    distrusted one that was right (the judge's verdict, planner.deviation.wrong)."""
    ok = np.isfinite(dmax)
    trusted = pred[ok] < dmax[ok]
    bad = np.asarray(wrong, dtype=bool)[ok]
    n = int(ok.sum())
    return {
        "n_judged": n,
        "trusted": int(trusted.sum()),
        "trusted_and_wrong": int((trusted & bad).sum()),
        "distrusted_and_right": int((~trusted & ~bad).sum()),
        "trusted_and_wrong_rate": None if trusted.sum() == 0 else float((trusted & bad).sum() / trusted.sum()),
        "distrusted_and_right_rate": None if (~trusted).sum() == 0 else float((~trusted & ~bad).sum() / (~trusted).sum()),
    }


def train_pair(df: pd.DataFrame, skill: str, model: str, config: TrainConfig) -> PairResult:
    """Train on the `train` rows, stop early on 5 % of them (or on `val`), choose dmax on `val`, report
    metrics on `test` (original units). `df`: one pair's table as `load_table` returns it (its schema held)."""
    name = pair_name(skill, model)
    if len(df) == 0:
        raise TrainError(f"table of {name} is empty; collect episodes that execute {skill}")
    cols = list(feature_names(skill))  # the table passed its schema at load_table (pipeline/runs/table_schema.py)
    parts = {s: df[df["split"] == s] for s in ("train", "val", "test")}
    if len(parts["train"]) == 0:
        raise TrainError(f"table of {name} has no train rows")
    xy = {s: (p[cols].to_numpy(np.float64), p["deviation"].to_numpy(np.float64)) for s, p in parts.items()}
    if config.early_stopping == "augmented":
        x_tr, y_tr = xy["train"]
        stop = early_stop_rows(len(x_tr), config.seed)
        fit_rows, stop_rows = (x_tr[~stop], y_tr[~stop]), (x_tr[stop], y_tr[stop])
    else:
        fit_rows, stop_rows = xy["train"], xy["val"]
    t0 = time.perf_counter()
    res = fit(*fit_rows, *stop_rows, config)
    elapsed = time.perf_counter() - t0
    x_val, y_val = xy["val"]
    pred_val = predict_state(res.best_state, config, res.x_scaler, res.y_scaler, x_val) if len(x_val) else np.zeros(0)
    val_tasks = parts["val"]["task"].astype(str).to_numpy()
    dmax, dmax_source = dmax_per_task(skill, val_tasks, pred_val, y_val, config.dmax, config.dmax_precision)
    # Table 5's thresholds (dmax = "paper") never fall below Table 5: no warning for them
    warnings = [*res.warnings, *trusted_nowhere(skill, model, dmax, val_tasks, pred_val)]
    x_test, y_test = xy["test"]
    pred = predict_state(res.best_state, config, res.x_scaler, res.y_scaler, x_test) if len(x_test) else np.zeros(0)
    test_tasks = parts["test"]["task"].astype(str)
    test_dmax = np.array([dmax.get(t, np.nan) for t in test_tasks], dtype=np.float64)
    m = error_metrics(pred, y_test, test_dmax, row_dmax(test_tasks, skill), config.c1, config.c2)
    rates = precondition_rates(pred, parts["test"]["wrong"].to_numpy(bool), test_dmax)
    tasks = sorted(set(df["task"].astype(str)))
    observed = df.loc[df["augmentation"] == "none", "deviation"].to_numpy(np.float64)
    metrics = {
        "skill": skill,
        "model": model,
        "n_train": len(parts["train"]),
        "n_val": len(parts["val"]),
        "early_stopping": config.early_stopping,
        "n_stop": len(stop_rows[0]),
        "n_test": len(parts["test"]),
        "epochs_run": res.epochs_run,
        "best_epoch": res.best_epoch,
        "stopped_early": res.stopped_early,
        "best_val_loss": min(res.val_loss) if res.val_loss else None,  # standardised units
        "test_mae_cm": m["test_mae_cm"],
        "test_asym_loss": m["test_asym_loss"],
        "frac_under_2cm": m["frac_under_2cm"],
        "max_under_cm": m["max_under_cm"],
        "precision": m["precision"],
        "recall": m["recall"],
        "n_precondition": m["n_precondition"],
        "test_preconditions": rates,
        "dmax": {t: v for t, v in dmax.items() if t in tasks},  # of the tasks whose rows trained it
        "deviation_mean_cm": float(observed.mean() * 100) if observed.size else None,
        "deviation_std_cm": float(observed.std() * 100) if observed.size else None,
        "train_time_s": elapsed,
        "warnings": warnings,
    }
    return PairResult(res, metrics, tasks, dmax, dmax_source)


def resolve_pairs(requested: Iterable[str | tuple[str, str]] | None, dataset: dict, data_dir: Path) -> list[str]:
    available = sorted(dataset["pairs"])
    if requested is None:
        return available
    names = []
    for p in requested:
        name = p if isinstance(p, str) else pair_name(*p)
        try:
            split_pair_name(name)
        except ValueError:
            raise TrainError(f"{name!r} is not a <skill>__<model> pair; {data_dir} has "
                             f"{', '.join(available) or 'none'}") from None
        if name not in dataset["pairs"]:
            raise TrainError(
                f"pair {name} has no table in {data_dir} (available: {', '.join(available) or 'none'}); "
                "collect episodes with that skill and model, then run `pipe augment`"
            )
        names.append(name)
    return list(dict.fromkeys(names))


def hyperparameters(config: TrainConfig, base_seed: int) -> dict:
    """What fixes an MDE's training besides its rows: recorded in meta.json, compared on resume."""
    return {**asdict(config), "optimizer": "adam", "loss": "asymmetric (c1 under, c2 over)",
            "standardised": ["features", "target"], "base_seed": base_seed}


def shared_settings(hyperparameters: dict) -> dict:
    """An MDE's hyperparameters less its own seed (drawn from base_seed and its name): what all the MDEs
    of one directory share."""
    return {k: v for k, v in hyperparameters.items() if k != "seed"}


def pair_entry(meta: dict) -> dict:
    """A pair's entry in metrics.json, from the meta.json `pipe train` wrote for it."""
    return {**meta["metrics"], "seed": (meta.get("hyperparameters") or {}).get("seed"), "tasks": meta["tasks"]}


def finished_pair(pdir: Path, config: TrainConfig, dataset: dict, base_seed: int) -> dict | None:
    """The meta.json of an MDE already trained in `pdir` with these settings on this dataset, its
    weights intact (so a rerun keeps it instead of training it again: the same bytes); else None."""
    try:
        meta = read_meta(pdir)  # its declared schema, this tool's version among it
        same = (meta.get("dataset_hash") == dataset["content_hash"] and meta.get("metrics") is not None
                and meta.get("hyperparameters") == hyperparameters(config, base_seed)
                and all(sha256_file(pdir / f) == sha for f, sha in meta["weights"]["sha256"].items()))
    except (MDELoadError, OSError):  # none there, another version's, damaged, or a weights file gone
        return None
    return meta if same else None


def _meta(name: str, skill: str, model: str, result: PairResult, config: TrainConfig, dataset: dict, sha: dict,
          base_seed: int) -> dict:
    res = result.fit
    return {
        "schema_version": SCHEMA_VERSION,
        "kind": META_KIND,
        "pair": name,
        "skill": skill,
        "model": model,
        "tasks": result.tasks,
        "feature_names": list(feature_names(skill)),
        "scaler": {"features": res.x_scaler.as_dict(), "target": res.y_scaler.as_dict()},
        "architecture": {"type": "mlp", "in_dim": len(feature_names(skill)), "hidden": config.hidden,
                         "layers": config.layers, "activation": "relu", "output": "deviation_m"},
        "dmax": {t: v for t, v in result.dmax.items() if t in result.tasks},
        "dmax_source": {t: v for t, v in result.dmax_source.items() if t in result.tasks},
        "deviation": dataset.get("parameters", {}).get("deviation", "paper"),
        "hyperparameters": hyperparameters(config, base_seed),
        "dataset_hash": dataset["content_hash"],
        "state_layout": layout(),
        "weights": {"best": WEIGHTS_FILE, "last": LAST_FILE, "sha256": sha},
        "metrics": result.metrics,
    }


def training_units(dataset: dict, names: list[str], per_task: bool) -> list[tuple[str | None, str]]:
    """(task, pair) of each MDE `train_all` writes: task None for an MDE pooled over every task's rows,
    else one per task whose rows the pair's table holds (tasks in planner.constants.TASKS order)."""
    if not per_task:
        return [(None, n) for n in names]
    return [(t, n) for t in TASKS for n in names if t in dataset["pairs"][n]["tasks"]]


def _check_layout(out: Path, per_task: bool) -> None:
    """One MDE directory holds one layout: pooled pair dirs, or one dir of pairs per task."""
    if not out.is_dir():
        return
    pooled = any((p / META_FILE).is_file() for p in out.iterdir() if p.is_dir())
    by_task = per_task_sets(out)
    if per_task and pooled:
        raise TrainError(f"{out} holds MDEs pooled over the tasks; train per task into another --out")
    if not per_task and by_task:
        raise TrainError(f"{out} holds MDEs trained per task ({', '.join(by_task)}); train pooled MDEs into "
                         f"another --out, or train with per_task")


def _mde_sets(out: Path, per_task: bool) -> list[Path]:
    """The directories that hold `<skill>__<model>/` MDEs: OUT, or each OUT/<task> with per_task."""
    return [out / t for t in per_task_sets(out)] if per_task else [out]


def _check_same_training(out: Path, data_dir: Path, dataset: dict, config: TrainConfig, seed: int) -> None:
    """One MDE directory holds one dataset's MDEs trained with one set of settings, so that metrics.json
    (one dataset hash and one set of hyperparameters for all its pairs) and eval's report (which reads
    one MDE's settings) stay true: a run that would mix its MDEs with others, or replace finished ones,
    is refused before it writes. What a meta.json leaves unrecorded is not judged, nor is an MDE whose
    meta.json does not load (it is trained again when asked, and never listed in metrics.json)."""
    want = shared_settings(hyperparameters(config, seed))
    for mde_dir in sorted(m.parent for s in _mde_sets(out, config.per_task) for m in s.glob(f"*/{META_FILE}")):
        try:
            meta = read_meta(mde_dir)
        except MDELoadError:
            continue
        name = mde_dir.relative_to(out)
        made_from = meta.get("dataset_hash")
        if made_from not in (None, dataset["content_hash"]):
            raise TrainError(f"{out} holds MDEs trained on another dataset than {data_dir} ({name}: dataset "
                             f"{made_from[:12]}); train into a new --out, or on the dataset they came from")
        have = meta.get("hyperparameters")
        if have is not None and (key := first_difference(shared_settings(have), want)) is not None:
            raise TrainError(f"{out} holds MDEs trained with other settings ({name}: {key} {have.get(key)}, not "
                             f"{want.get(key)}); train into a new --out, or with the settings they were trained with")


def train_all(
    data_dir: str | os.PathLike,
    out_dir: str | os.PathLike,
    *,
    pairs: Iterable[str | tuple[str, str]] | None = None,
    seed: int = 0,
    config: TrainConfig | None = None,
    plots: bool = True,
    progress: Callable[[str, dict], None] | None = None,
) -> dict:
    """Train the MDEs of `data_dir` (default: every pair) into `out_dir`; returns metrics.json's content.

    Pooled (the default) writes `<skill>__<model>/` per pair; with `config.per_task`, each task's rows
    train their own MDEs in `<task>/<skill>__<model>/`, with a metrics.json per task, and the top
    metrics.json names them `<task>/<skill>__<model>`. `progress(name, metrics)` is called after each
    MDE (for a CLI's live output). An MDE directory holds one dataset's MDEs trained with one set of
    settings: MDEs there of another dataset or other settings are refused (TrainError); those trained
    earlier on the same dataset with the same settings are kept, with their metrics.
    """
    with sole_writer(Path(out_dir)):  # one run writes an MDE directory at a time
        return _train_all(Path(data_dir), Path(out_dir), pairs, seed, config, plots, progress)


def _train_all(data_dir: Path, out: Path, pairs: Iterable[str | tuple[str, str]] | None, seed: int,
               config: TrainConfig | None, plots: bool, progress: Callable[[str, dict], None] | None) -> dict:
    config = replace(config or TrainConfig(), seed=seed)
    try:
        dataset = read_dataset(data_dir)
    except DatasetError as e:
        raise TrainError(str(e)) from None
    names = resolve_pairs(pairs, dataset, data_dir)
    _check_layout(out, config.per_task)
    _check_same_training(out, data_dir, dataset, config, seed)
    t_all = time.perf_counter()
    tables: dict[str, pd.DataFrame] = {}
    results: dict[Path, dict[str, dict]] = {}
    for task, name in training_units(dataset, names, config.per_task):
        skill, model = split_pair_name(name)
        if name not in tables:
            try:
                tables[name] = load_table(data_dir, name, dataset)
            except (DatasetError, OSError) as e:
                raise TrainError(f"cannot read the table of {name}: {e}") from None
        df = tables[name] if task is None else tables[name][tables[name]["task"] == task]
        label = name if task is None else f"{task}/{name}"
        pair_cfg = replace(config, seed=pair_seed(seed, label))
        set_dir = out if task is None else out / task
        pdir = set_dir / name
        done = finished_pair(pdir, pair_cfg, dataset, seed)
        if done is not None:  # trained before with these settings (an interrupted or repeated run)
            results.setdefault(set_dir, {})[name] = pair_entry(done)
        else:
            try:
                result = train_pair(df, skill, model, pair_cfg)
            except TrainError as e:
                raise TrainError(f"{e} ({task} rows)" if task else str(e)) from None
            pdir.mkdir(parents=True, exist_ok=True)
            sha = {
                WEIGHTS_FILE: save_weights(pdir / WEIGHTS_FILE, result.fit.best_state),
                LAST_FILE: save_weights(pdir / LAST_FILE, result.fit.last_state),
            }
            if plots:
                plot_learning_curve(result.fit.train_loss, result.fit.val_loss,
                                    result.fit.best_epoch if result.fit.val_loss else None,
                                    set_dir / PLOTS_DIR / f"{name}.png", title=label)
            write_meta(pdir, _meta(name, skill, model, result, pair_cfg, dataset, sha, seed))  # last: the dir is complete
            results.setdefault(set_dir, {})[name] = {**result.metrics, "seed": pair_cfg.seed, "tasks": result.tasks}
        # after every MDE, so that an interrupted run's metrics.json never describes weights it replaced
        _write_metrics(out, config, dataset, seed, results, time.perf_counter() - t_all)
        if progress is not None:
            progress(label, results[set_dir][name])
    return _write_metrics(out, config, dataset, seed, results, time.perf_counter() - t_all)


def _write_metrics(out: Path, config: TrainConfig, dataset: dict, seed: int, results: dict[Path, dict[str, dict]],
                   total_time_s: float) -> dict:
    """metrics.json (and each task's with per-task MDEs): this call's pairs, and those of earlier calls
    on the same dataset whose MDE dir still exists."""
    common = {"schema_version": SCHEMA_VERSION, "dataset_hash": dataset["content_hash"], "seed": seed,
              "hyperparameters": {k: v for k, v in asdict(config).items() if k != "seed"}}
    sets = _mde_sets(out, config.per_task)  # every trained set's dir exists
    merged: dict[str, dict] = {}
    for set_dir in sets:
        pairs_here = _previous_pairs(set_dir, dataset["content_hash"], shared_settings(hyperparameters(config, seed)),
                                     keep_out=set(results.get(set_dir, {})))
        pairs_here.update(results.get(set_dir, {}))
        if config.per_task:
            write_json({**common, "task": set_dir.name, "pairs": dict(sorted(pairs_here.items()))},
                       set_dir / METRICS_FILE)
            merged.update({f"{set_dir.name}/{k}": v for k, v in pairs_here.items()})
        else:
            merged = pairs_here
    metrics = {**common, "pairs": dict(sorted(merged.items())), "total_time_s": total_time_s}
    write_json(metrics, out / METRICS_FILE)
    return metrics


def _previous_pairs(out: Path, dataset_hash: str, settings: dict, keep_out: set[str]) -> dict[str, dict]:
    """The metrics of MDEs an earlier call trained in `out` on the same dataset with the same settings,
    from their meta.json (its declared schema); a damaged one is left out, as it is trained again when
    asked for."""
    pairs = {}
    for path in sorted(out.glob(f"*/{META_FILE}")):
        if path.parent.name in keep_out:
            continue
        try:
            meta = read_meta(path.parent)
        except MDELoadError:
            continue
        if (meta.get("dataset_hash") == dataset_hash and meta.get("metrics") is not None
                and shared_settings(meta.get("hyperparameters") or {}) == settings):
            pairs[path.parent.name] = pair_entry(meta)
    return pairs


SUMMARY_KEYS = (
    "pair", "n_train", "n_val", "n_test", "epochs_run", "best_epoch",
    "test_mae_cm", "test_asym_loss", "frac_under_2cm", "precision", "recall", "dmax", "train_time_s",
)


def summary_rows(metrics: dict) -> list[dict]:
    """One flat row per pair (keys SUMMARY_KEYS), from metrics.json's content or its `pairs` mapping."""
    pairs = metrics.get("pairs", metrics) if isinstance(metrics, dict) else {}
    rows = []
    for name in sorted(pairs):
        m = pairs[name]
        rows.append({"pair": name, **{k: m.get(k) for k in SUMMARY_KEYS[1:]}})
    return rows

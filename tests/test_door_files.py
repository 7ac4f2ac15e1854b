"""The files the pipeline reads besides episodes and manifests, checked against their declared schemas:
trials.jsonl lines, dataset.json, an MDE's meta.json. A damaged file is one line naming the file,
the field and the fix (exit 2 through the CLI), never a traceback or a silent acceptance."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from cli_helpers import run_cli
from mde_helpers import write_hand_mde
from test_door import make_run, one_line_exit_2
from test_results import trial

from pipeline.augment.config import AugmentConfig
from pipeline.augment.runs import load_runs
from pipeline.augment.source import DatasetError
from pipeline.augment.tables import DATASET_FILE, build_tables, dataset_hash, frame_hash, load_table, read_dataset
from pipeline.runs.trials import TRIALS, read_trials
from planner.errors import UserError
from planner.mde import MDE, MDELoadError, read_meta

TASK = "rod-in-box"

# --------------------------------------------------------------------------- trials.jsonl


def write_trials(out: Path, lines: list) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / TRIALS).write_text("".join((x if isinstance(x, str) else json.dumps(x)) + "\n" for x in lines))


DROP = object()  # the key left out

BAD_TRIALS = {
    "seed as text": ("seed", "3"),
    "negative seed": ("seed", -1),
    "unknown method": ("method", "teleport"),
    "unknown task": ("task", "rod-in-space"),
    "NaN time": ("planning_time_s", float("nan")),
    "negative time": ("planning_time_s", -1.0),
    "goal as text": ("goal_reached", "yes"),
    "evals not a table": ("model_evals", [1, 2]),
    "plan of an unknown skill": ("plan", [{"skill": "juggle", "model": "simulator", "params": [0.1]}]),
    "no plan": ("plan", DROP),
    "evals per model, not per skill": ("model_evals", {"simulator": 4}),
    "executed step without verdicts": ("executed", [{"skill": "pick", "model": "simulator", "terminated": False}]),
    "verdict as text": ("executed", [{"skill": "pick", "model": "simulator", "terminated": False, "models": {
        "simulator": {"wrong": "false", "deviation": 0.0, "contact_mismatches": 0}}}]),
    "planned-with model not judged": ("executed", [{"skill": "pick", "model": "simulator", "terminated": False, "models": {
        "analytical-pick-place": {"wrong": False, "deviation": 0.0, "contact_mismatches": 0}}}]),
    "tree node of two numbers": ("tree", [{"queue": "anchor", "state": [1.0, 2.0]}]),
    "tree node of an unknown queue": ("tree", [{"queue": "queue_7", "state": [0.0] * 16}]),
}


@pytest.mark.parametrize("case", list(BAD_TRIALS))
def test_a_trial_line_that_breaks_the_schema_is_refused_with_file_line_and_field(tmp_path, case):
    field, value = BAD_TRIALS[case]
    bad = trial(TASK, "ours", 3, True, 1.0)
    if value is DROP:
        del bad[field]
    else:
        bad[field] = value
    write_trials(tmp_path, [trial(TASK, "ours", 1, True, 1.0), bad])
    with pytest.raises(UserError) as e:
        read_trials(tmp_path)
    msg = str(e.value)
    assert "\n" not in msg and f"{TRIALS} line 2" in msg and f"'{field}" in msg and "delete that line" in msg


@pytest.mark.parametrize("field, step", [
    ("plan", {"skill": "open-drawer", "model": "simulator", "params": [0.1]}),
    ("executed", {"skill": "pick", "model": "analytical-drawer", "terminated": False, "models": {
        "analytical-drawer": {"wrong": False, "deviation": 0.0, "contact_mismatches": 0}}}),
])
def test_a_trial_step_of_another_task_s_skills_or_models_is_refused(tmp_path, field, step):
    bad = trial(TASK, "ours", 3, True, 1.0)
    bad[field] = [step]
    write_trials(tmp_path, [bad])
    with pytest.raises(UserError, match=rf"line 1: .*{field} step 0: .* is not one of rod-in-box's skills and models"):
        read_trials(tmp_path)


def test_a_cut_last_trial_line_is_skipped_but_a_whole_garbage_line_refused(tmp_path):
    good = trial(TASK, "ours", 1, True, 1.0)
    (tmp_path / TRIALS).write_text(json.dumps(good) + "\n" + json.dumps(good)[:30])  # cut: no newline
    assert read_trials(tmp_path) == [dict(good, tree=[])]  # as declared: no tree recorded
    write_trials(tmp_path, [good, json.dumps(good)[:30]])  # the same text, ended: damage, not a crash
    with pytest.raises(UserError, match="line 2: not valid JSON"):
        read_trials(tmp_path)


def test_view_refuses_a_bad_trial_line_with_one_line(tmp_path, monkeypatch, capsys):
    bad = dict(trial(TASK, "ours", 3, True, 1.0), planning_time_s="slow")
    write_trials(tmp_path / "EVAL", [bad])
    code, text = run_cli(monkeypatch, capsys, "view", str(tmp_path / "EVAL"), "--save", str(tmp_path / "x.rrd"),
                         "--quiet")
    one_line_exit_2(code, text, "line 1", "planning_time_s")


# --------------------------------------------------------------------------- dataset.json


@pytest.fixture(scope="module")
def base_data(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("data")
    build_tables(load_runs([make_run(root / "run", 4)]), root / "data", AugmentConfig(n_noise=1))
    return root / "data"


@pytest.fixture
def data(base_data, tmp_path) -> Path:
    import shutil

    return Path(shutil.copytree(base_data, tmp_path / "data"))


def edit_dataset(data: Path, change, rehash: bool = False) -> None:
    ds = json.loads((data / DATASET_FILE).read_text())
    change(ds)
    if rehash:  # as a careful forger would: the edit is then caught only by what it breaks
        ds["content_hash"] = dataset_hash(ds)
    (data / DATASET_FILE).write_text(json.dumps(ds))


def _first_pair(ds: dict) -> dict:
    return ds["pairs"][sorted(ds["pairs"])[0]]


BAD_DATASETS = {
    "a list": (lambda ds: ds.clear(), "[]", "not a JSON object"),
    "not UTF-8": (None, b"\xff\xfe{", "not valid JSON"),
    "pair file out of the dataset": (lambda ds: _first_pair(ds).update(file="../../etc/passwd"), None, "'pairs."),
    "pair file of another pair": (lambda ds: _first_pair(ds).update(file="tables/x.parquet"), None, "file must be"),
    "no content hash": (lambda ds: ds.pop("content_hash"), None, "content_hash"),
    "unknown split": (lambda ds: ds["splits"].update(holdout=[]), None, "splits"),
    "bad sha": (lambda ds: _first_pair(ds).update(sha256="abc"), None, "sha256"),
    "negative seed": (lambda ds: ds["parameters"].update(seed=-1), None, "parameters.seed"),
    "pairs a list": (lambda ds: ds.update(pairs=[1]), None, "pairs"),
    "an episode moved between splits": (lambda ds: ds["splits"]["test"].append(ds["splits"]["train"].pop()), None,
                                        "content_hash"),
    "a count edited": (lambda ds: _first_pair(ds)["rows"].update(train=_first_pair(ds)["rows"]["train"] + 1), None,
                       "content_hash"),
}


@pytest.mark.parametrize("case", list(BAD_DATASETS))
def test_a_damaged_dataset_json_is_refused_with_one_line(data, case):
    change, raw, word = BAD_DATASETS[case]
    read_dataset(data)  # fine before
    if change is not None:
        edit_dataset(data, change)
    if isinstance(raw, bytes):
        (data / DATASET_FILE).write_bytes(raw)
    elif raw is not None:
        (data / DATASET_FILE).write_text(raw)
    with pytest.raises(DatasetError) as e:
        read_dataset(data)
    assert "\n" not in str(e.value) and word in str(e.value) and DATASET_FILE in str(e.value)


def test_a_garbage_table_is_refused_with_one_line(data):
    ds = read_dataset(data)
    name = sorted(ds["pairs"])[0]
    (data / ds["pairs"][name]["file"]).write_bytes(b"PAR1 not a parquet file")
    with pytest.raises(DatasetError, match="not a readable parquet table"):
        load_table(data, name)


BAD_TABLES = {  # a table rewritten with its hash recorded anew: only the schema can tell
    "unknown split": (lambda df: df.assign(split=df["split"].where(df.index != 0, "holdout")), "split"),
    "infinite feature": (lambda df: df.assign(**{df.columns[1]: df[df.columns[1]].where(df.index != 0, float("inf"))}),
                         "finite"),
    "negative deviation": (lambda df: df.assign(deviation=df["deviation"].where(df.index != 0, -0.01)), "deviation"),
    "NaN feature": (lambda df: df.assign(**{df.columns[0]: df[df.columns[0]].where(df.index != 0, float("nan"))}),
                    "null"),
    "unknown task": (lambda df: df.assign(task="rod-in-cup"), "task"),
    "unknown augmentation": (lambda df: df.assign(augmentation="mirror"), "augmentation"),
    "float32 deviation": (lambda df: df.assign(deviation=df["deviation"].astype("float32")), "deviation"),
    "column dropped": (lambda df: df.drop(columns=["wrong"]), "wrong"),
    "extra column": (lambda df: df.assign(extra=1.0), "extra"),
}


@pytest.mark.parametrize("case", list(BAD_TABLES))
def test_a_table_that_breaks_its_schema_is_refused_even_with_its_hash_recorded(data, case):
    change, word = BAD_TABLES[case]
    ds = read_dataset(data)
    name = sorted(ds["pairs"])[0]
    df = change(load_table(data, name))
    df.to_parquet(data / ds["pairs"][name]["file"])
    edit_dataset(data, lambda d: d["pairs"][name].update(sha256=frame_hash(df)), rehash=True)
    with pytest.raises(DatasetError) as e:
        load_table(data, name)
    assert "\n" not in str(e.value) and "table schema" in str(e.value) and word in str(e.value)


def test_a_row_in_another_split_than_its_episodes_is_refused_even_with_its_hash_recorded(data):
    ds = read_dataset(data)
    name = sorted(ds["pairs"])[0]
    df = load_table(data, name)
    test_row = df.index[df["split"] == "test"][0]
    episode = df.loc[test_row, "source_episode"]
    df = df.assign(split=df["split"].where(df.index != test_row, "train"))  # a test row trained on: a leak
    df.to_parquet(data / ds["pairs"][name]["file"])
    edit_dataset(data, lambda d: d["pairs"][name].update(sha256=frame_hash(df)), rehash=True)
    with pytest.raises(DatasetError) as e:
        load_table(data, name)
    assert str(e.value).endswith(f"has a train row of episode {episode}, which dataset.json puts in test; rebuild "
                                 "with `pipe augment`")


def test_train_cli_refuses_a_damaged_dataset_json(data, tmp_path, monkeypatch, capsys):
    edit_dataset(data, lambda ds: _first_pair(ds).update(file="/etc/passwd"))
    code, text = run_cli(monkeypatch, capsys, "train", str(data), "--out", str(tmp_path / "M"), "--quiet")
    one_line_exit_2(code, text, DATASET_FILE, "file")


# --------------------------------------------------------------------------- meta.json


def edit_meta(d: Path, change) -> None:
    meta = json.loads((d / "meta.json").read_text())
    change(meta)
    (d / "meta.json").write_text(json.dumps(meta))


BAD_METAS = {
    "huge hidden": (lambda m: m["architecture"].update(hidden=10**8), "architecture.hidden"),
    "huge layers": (lambda m: m["architecture"].update(layers=10**8), "architecture.layers"),
    "hidden as text": (lambda m: m["architecture"].update(hidden="abc"), "architecture.hidden"),
    "mean as text": (lambda m: m["scaler"]["features"].update(mean=["0"] * 7), "scaler.features.mean"),
    "infinite dmax": (lambda m: m.update(dmax={TASK: float("inf")}), "dmax"),
    "NaN dmax": (lambda m: m.update(dmax={TASK: float("nan")}), "dmax"),
    "dmax of an unknown task": (lambda m: m.update(dmax={"rod-in-space": 0.02}), "dmax"),
    "weights a string": (lambda m: m.update(weights="x"), "weights"),
    "bad recorded sha": (lambda m: m["weights"]["sha256"].update({"weights.safetensors": "zz"}), "sha256"),
}


@pytest.mark.parametrize("case", list(BAD_METAS))
def test_a_damaged_meta_is_refused_with_one_line(tmp_path, case):
    change, word = BAD_METAS[case]
    d = write_hand_mde(tmp_path, "pick", "simulator", [TASK])
    MDE.load(d)
    edit_meta(d, change)
    with pytest.raises(MDELoadError) as e:
        MDE.load(d)
    assert "\n" not in str(e.value) and word in str(e.value) and "meta.json" in str(e.value)


@pytest.mark.parametrize("change, field", [
    (lambda m: m.pop("weights"), "weights"),  # a resumed `pipe train` reads weights.sha256
    (lambda m: m["weights"].pop("sha256"), "weights.sha256"),
    (lambda m: m.update(metrics={"warnings": 5}), "metrics.warnings"),  # `pipe train` prints each
])
def test_a_meta_without_what_its_readers_read_is_refused_at_the_door(tmp_path, change, field):
    d = write_hand_mde(tmp_path, "pick", "simulator", [TASK])
    edit_meta(d, change)
    with pytest.raises(MDELoadError, match=rf"meta.json: field '{field}'"):
        read_meta(d)


@pytest.mark.parametrize("how", ["not UTF-8", "a directory"])
def test_an_unreadable_meta_is_refused_with_one_line(tmp_path, how):
    d = write_hand_mde(tmp_path, "pick", "simulator", [TASK])
    if how == "a directory":
        (d / "meta.json").unlink()
        (d / "meta.json").mkdir()
    else:
        (d / "meta.json").write_bytes(b'{"skill": "\xff"}')
    with pytest.raises(MDELoadError) as e:
        read_meta(d)
    assert "\n" not in str(e.value) and "meta.json" in str(e.value)

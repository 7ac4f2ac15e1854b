"""What MDE loading accepts and refuses, on hand-made MDE dirs (no training): meta fields, tensor names,
shapes and values, scalers, directory names, tasks and dmax."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from mde_helpers import FLOOR, write_hand_mde

from planner.constants import SCHEMA_VERSION
from planner.digest import sha256_file
from planner.mde import MDE, MDELoadError, MDESet, read_meta, task_mdes_dir


def edit_meta(d: Path, change) -> None:
    meta = json.loads((d / "meta.json").read_text())
    change(meta)
    (d / "meta.json").write_text(json.dumps(meta))


def write_tensors(d: Path, tensors: dict[str, np.ndarray]) -> None:
    from safetensors.numpy import save_file

    save_file(tensors, str(d / "weights.safetensors"))
    sha = sha256_file(d / "weights.safetensors")
    edit_meta(d, lambda m: m["weights"]["sha256"].update({"weights.safetensors": sha}))


def set_path(meta: dict, path: str, value) -> None:
    *head, last = path.split(".")
    for k in head:
        meta = meta[k]
    if value is KeyError:
        del meta[last]
    else:
        meta[last] = value


N = 7  # pick: 3 distances and 4 parameters

BAD_META = {
    "unknown model": ("model", "teleporter"),
    "unknown skill": ("skill", "juggle"),
    "tasks not a list": ("tasks", "rod-in-box"),
    "no tasks": ("tasks", []),
    "unknown task": ("tasks", ["rod-in-box", "rod-in-space"]),
    "feature mean too short": ("scaler.features.mean", [0.0] * (N - 1)),
    "feature std too long": ("scaler.features.std", [1.0] * (N + 1)),
    "two target means": ("scaler.target.mean", [0.0, 0.0]),
    "two target stds": ("scaler.target.std", [1.0, 1.0]),
    "in_dim": ("architecture.in_dim", N + 1),
    "no hidden units": ("architecture.hidden", 0),
    "no layers": ("architecture.layers", 0),
    "tanh": ("architecture.activation", "tanh"),
    "no scaler": ("scaler", KeyError),
    "no architecture": ("architecture", KeyError),
    "no target scaler": ("scaler.target", KeyError),
    "no schema": ("schema_version", KeyError),
    # what `pipe train` records beside may be left out, but not be malformed
    "unknown deviation": ("deviation", "euclid"),
    "dataset hash": ("dataset_hash", "abc"),
    "hyperparameters a list": ("hyperparameters", [64, 2]),
    "metrics a number": ("metrics", 3),
    "verdicts half there": ("metrics", {"test_preconditions": {"n_judged": 4, "trusted": 2}}),
    "negative verdicts": ("metrics", {"test_preconditions": {"n_judged": 4, "trusted": -1, "trusted_and_wrong": 0,
                                                            "distrusted_and_right": 0}}),
    "metrics dmax not a number": ("metrics", {"dmax": {"rod-in-box": "low"}}),
}


@pytest.mark.parametrize("case", list(BAD_META))
def test_meta_fields_are_checked(tmp_path, case):
    d = write_hand_mde(tmp_path, "pick", "simulator", ["rod-in-box"])
    MDE.load(d)  # fine before the change
    path, value = BAD_META[case]
    edit_meta(d, lambda m: set_path(m, path, value))
    with pytest.raises(MDELoadError):
        read_meta(d)
    with pytest.raises(MDELoadError):
        MDE.load(d)


def test_meta_that_is_not_an_object_or_not_json(tmp_path):
    d = write_hand_mde(tmp_path, "pick", "simulator", ["rod-in-box"])
    (d / "meta.json").write_text("[1, 2]")
    with pytest.raises(MDELoadError, match="not a JSON object"):
        read_meta(d)
    (d / "meta.json").write_text("{cut")
    with pytest.raises(MDELoadError, match="not valid JSON"):
        read_meta(d)
    (d / "meta.json").unlink()
    with pytest.raises(MDELoadError, match="not found"):
        read_meta(d)


def test_smallest_network_loads_and_predicts_by_hand(tmp_path):
    # one hidden layer of one unit: MDE = 0.0225 + 0.2 (relu(z0) - 0.0625) with z0 = (d0 - 0.125) / 0.5
    d = write_hand_mde(tmp_path, "pick", "simulator", ["rod-in-box"])
    edit_meta(d, lambda m: m["architecture"].update(hidden=1))
    w0 = np.zeros((1, N), np.float32)
    w0[0, 0] = 1.0
    write_tensors(d, {"0.weight": w0, "0.bias": np.zeros(1, np.float32), "2.weight": np.ones((1, 1), np.float32),
                      "2.bias": np.array([-0.0625], np.float32)})
    mde = MDE.load(d)
    f = np.zeros((2, N))
    f[:, 0] = [0.125, 0.625]  # z0 = 0 and 1
    np.testing.assert_allclose(mde.predict(f), [FLOOR, 0.0225 + 0.2 * (1 - 0.0625)], rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="expects features"):
        mde.predict(np.zeros((1, 2, N)))


@pytest.mark.parametrize("case", ["missing tensor", "extra tensor", "wrong shape", "wrong bias shape", "nan",
                                  "inf bias", "float64", "float16", "int64"])
def test_tensors_are_checked(tmp_path, case):
    d = write_hand_mde(tmp_path, "pick", "simulator", ["rod-in-box"])
    t = {"0.weight": np.zeros((3, N), np.float32), "0.bias": np.zeros(3, np.float32),
         "2.weight": np.zeros((1, 3), np.float32), "2.bias": np.zeros(1, np.float32)}
    if case == "missing tensor":
        del t["2.bias"]
    elif case == "extra tensor":
        t["4.weight"] = np.zeros((1, 1), np.float32)
    elif case == "wrong shape":
        t["2.weight"] = np.zeros((3, 1), np.float32)
    elif case == "wrong bias shape":
        t["0.bias"] = np.zeros(4, np.float32)
    elif case == "nan":
        t["0.weight"][1, 2] = np.nan
    elif case == "inf bias":
        t["2.bias"][0] = np.inf
    else:  # right names and shapes, another dtype (float64 would load as well as float32 if unchecked)
        t["0.weight"] = t["0.weight"].astype(case)
    write_tensors(d, t)
    with pytest.raises(MDELoadError, match="float32" if case in ("float64", "float16", "int64") else None):
        MDE.load(d)


@pytest.mark.parametrize(("path", "value"), [("scaler.features.std", [1.0] * 6 + [0.0]),
                                             ("scaler.features.std", [1.0] * 6 + [-1.0]),
                                             ("scaler.features.std", [1.0] * 6 + [5e-324]),  # predictions NaN
                                             ("scaler.target.std", [0.0]), ("scaler.target.std", [-0.5]),
                                             ("scaler.target.std", [1e308])])  # every prediction trusted
def test_scaler_std_must_be_in_range(tmp_path, path, value):
    d = write_hand_mde(tmp_path, "pick", "simulator", ["rod-in-box"])
    edit_meta(d, lambda m: set_path(m, path, value))
    with pytest.raises(MDELoadError, match="std must be between"):
        MDE.load(d)


@pytest.mark.parametrize("dmax", [None, {}, {"rod-in-drawer": 0.03}, {"rod-in-box": 1e300}, "0.03"])
def test_dmax_must_be_a_bounded_threshold_for_each_task(tmp_path, dmax):
    # a meta without its dmax (or with a typo'd key) fell back on Table 5 without a word
    d = write_hand_mde(tmp_path, "pick", "simulator", ["rod-in-box"])
    edit_meta(d, lambda m: m.update(dmax=dmax) if dmax is not None else m.pop("dmax"))
    with pytest.raises(MDELoadError, match="dmax"):
        MDE.load(d)


def test_weights_load_only_with_their_recorded_sha(tmp_path):
    d = write_hand_mde(tmp_path, "pick", "simulator", ["rod-in-box"])
    assert MDE.load(d).skill == "pick"
    edit_meta(d, lambda m: m["weights"]["sha256"].update({"weights.safetensors": "0" * 64}))
    with pytest.raises(MDELoadError, match="does not match the sha256"):
        MDE.load(d)
    edit_meta(d, lambda m: m["weights"]["sha256"].pop("weights.safetensors"))
    with pytest.raises(MDELoadError, match="records no sha256 for weights.safetensors"):
        MDE.load(d)
    (d / "weights.safetensors").unlink()
    with pytest.raises(MDELoadError, match="not found"):
        MDE.load(d)


def test_set_for_a_task_skips_what_the_task_never_uses(tmp_path):
    write_hand_mde(tmp_path, "pick", "simulator", ["rod-in-box"])
    # open-drawer and analytical-drawer belong to rod-in-drawer only: skipped when planning rod-in-box
    write_hand_mde(tmp_path, "open-drawer", "simulator", ["rod-in-drawer"])
    write_hand_mde(tmp_path, "pick", "analytical-drawer", ["rod-in-drawer"])
    (tmp_path / "plots").mkdir()  # not an MDE dir
    ms = MDESet.load(tmp_path, "rod-in-box", complete=False)
    assert set(ms.mdes) == {("pick", "simulator")} and ("pick", "simulator") in ms
    assert ("open-drawer", "simulator") not in ms and ms.get("open-drawer", "simulator") is None
    assert ms.task == "rod-in-box" and ms.dmax == {("pick", "simulator"): 0.03}
    # ... but a pair rod-in-drawer uses and that was trained on rod-in-box only is refused for it
    with pytest.raises(MDELoadError, match="rod-in-box data only, not rod-in-drawer"):
        MDESet.load(tmp_path, "rod-in-drawer")


def test_set_refusals(tmp_path):
    with pytest.raises(MDELoadError, match="unknown task"):
        MDESet.load(tmp_path, "rod-in-space")
    drawer_only = tmp_path / "a"
    write_hand_mde(drawer_only, "open-drawer", "simulator", ["rod-in-drawer"])
    with pytest.raises(MDELoadError, match="none of the MDEs"):
        MDESet.load(drawer_only, "rod-in-box", complete=False)
    renamed = tmp_path / "b"
    d = write_hand_mde(renamed, "pick", "simulator", ["rod-in-box"])
    d.rename(renamed / "pick__analytical-pick-place")
    with pytest.raises(MDELoadError, match="meta.json is for pick__simulator"):
        MDESet.load(renamed, "rod-in-box", complete=False)
    # a dmax passed in, by skill or by pair, overrides the meta's
    other = tmp_path / "c"
    write_hand_mde(other, "open-drawer", "simulator", ["rod-in-drawer"])
    assert MDESet.load(other, "rod-in-drawer", dmax={"open-drawer": 0.5}, complete=False).dmax == {("open-drawer", "simulator"): 0.5}
    assert MDESet.load(other, "rod-in-drawer", dmax={"open-drawer__simulator": 0.25}, complete=False).dmax == {
        ("open-drawer", "simulator"): 0.25}


def test_schema_version_must_match(tmp_path):
    d = write_hand_mde(tmp_path, "pick", "simulator", ["rod-in-box"])
    edit_meta(d, lambda m: m.update(schema_version=SCHEMA_VERSION + 1))
    with pytest.raises(MDELoadError, match="schema_version"):
        MDE.load(d)


def test_a_set_for_planning_must_hold_every_pair_its_task_plans_with(tmp_path):
    # the default load is the planner's: a missing pair would make its precondition hold everywhere
    for skill in ("pick", "lift-and-drop"):
        write_hand_mde(tmp_path, skill, "simulator", ["rod-in-box"])
    with pytest.raises(MDELoadError, match="no usable MDE for pick__analytical-pick-place"):
        MDESet.load(tmp_path, "rod-in-box")
    for skill in ("pick", "lift-and-drop"):
        write_hand_mde(tmp_path, skill, "analytical-pick-place", ["rod-in-box"])
    assert len(MDESet.load(tmp_path, "rod-in-box").mdes) == 4


def test_dmax_comes_from_the_override_then_the_meta(tmp_path):
    write_hand_mde(tmp_path, "pick", "simulator", ["rod-in-box", "rod-in-drawer"])
    write_hand_mde(tmp_path, "lift-and-drop", "simulator", ["rod-in-box", "rod-in-drawer"])
    edit_meta(tmp_path / "pick__simulator", lambda m: m["dmax"].update({"rod-in-box": 0.0123}))
    box = MDESet.load(tmp_path, "rod-in-box", complete=False)
    assert box.dmax == {("pick", "simulator"): 0.0123, ("lift-and-drop", "simulator"): 0.08}  # each meta's
    drawer = MDESet.load(tmp_path, "rod-in-drawer", complete=False)
    assert drawer.dmax == {("pick", "simulator"): 0.03, ("lift-and-drop", "simulator"): 0.05}
    assert MDESet.load(tmp_path, "rod-in-box", dmax={"pick": 0.5}, complete=False).dmax[("pick", "simulator")] == 0.5


def test_widened_trusts_up_to_one_plus_band_times_dmax(tmp_path):
    write_hand_mde(tmp_path, "pick", "simulator", ["rod-in-box"])
    ms = MDESet.load(tmp_path, "rod-in-box", complete=False)
    assert ms.widened(0.5).dmax == {("pick", "simulator"): pytest.approx(0.045)}
    assert ms.widened(0.0).dmax == ms.dmax and ms.widened(0.5).mdes is ms.mdes
    for bad in (-0.1, float("inf"), float("nan")):
        with pytest.raises(ValueError, match="exploration band"):
            ms.widened(bad)


def test_a_dmax_below_every_validation_row_may_be_negative_and_loads(tmp_path):
    # found in a run: the lowest validation prediction (-0.0018 m) was a wrong row, and the meta
    # schema refused the dmax `pipe train` had just written
    from pipeline.train.dmax import choose_dmax

    d = choose_dmax(np.array([-0.0018, 0.02]), np.array([0.2, 0.0]), 0.05, 0.95)
    assert d == pytest.approx(-0.0018)
    write_hand_mde(tmp_path, "pick", "simulator", ["rod-in-box"])
    edit_meta(tmp_path / "pick__simulator", lambda m: m.update(dmax={"rod-in-box": d}))
    ms = MDESet.load(tmp_path, "rod-in-box", complete=False)
    assert ms.dmax[("pick", "simulator")] == pytest.approx(d)
    # widening moves a negative threshold up by band x |dmax|, never down
    assert ms.widened(0.5).dmax[("pick", "simulator")] == pytest.approx(-0.0009)
    assert ms.near_boundary(0.5).floor[("pick", "simulator")] == 0.0  # above its dmax: nothing trusted


def test_boundary_exploration_trusts_only_the_band_around_dmax():
    from planner.state import STATE_DIM

    class Fixed:  # an MDE predicting given deviations, one per row
        def __init__(self, values):
            self.values = np.asarray(values, dtype=np.float64)

        def predict(self, feats):
            assert len(feats) == len(self.values)
            return self.values

    pred = [0.0, 0.019, 0.02, 0.039, 0.04, 0.059, 0.06, 0.1]
    ms = MDESet(task="rod-in-box", mdes={("pick", "simulator"): Fixed(pred)}, dmax={("pick", "simulator"): 0.04})
    states, params = np.zeros((len(pred), STATE_DIM)), np.zeros((len(pred), 4))
    assert ms.precondition("pick", "simulator", states, params).tolist() == [True] * 4 + [False] * 4
    wide = ms.exploring("widen", 0.5)  # below 1.5 x dmax
    assert wide.precondition("pick", "simulator", states, params).tolist() == [True] * 6 + [False] * 2
    near = ms.exploring("boundary", 0.5)  # within [0.5, 1.5) x dmax: the sure ones fall to slower models
    assert near.dmax[("pick", "simulator")] == pytest.approx(0.06) and near.floor[("pick", "simulator")] == pytest.approx(0.02)
    assert near.precondition("pick", "simulator", states, params).tolist() == [False, False, True, True, True, True,
                                                                             False, False]
    assert ms.floor == {} and near.mdes is ms.mdes  # the planner's own set is untouched
    assert ms.exploring("boundary", 2.0).floor[("pick", "simulator")] == 0.0  # a floor never below 0


def test_a_committee_trusts_a_model_only_where_its_members_disagree():
    from planner.mde import Committee
    from planner.state import STATE_DIM

    class Fixed:  # an MDE predicting given deviations, one per row
        def __init__(self, values):
            self.values = np.asarray(values, dtype=np.float64)

        def predict(self, feats):
            return self.values

    pair = ("pick", "analytical-pick-place")

    def member(pred, dmax):
        return MDESet(task="rod-in-box", mdes={pair: Fixed(pred)}, dmax={pair: dmax})

    # rows: all members trust, none does, one of three does, two of three do (each with its own dmax)
    a, b, c = member([0.01, 0.09, 0.01, 0.01], 0.04), member([0.01, 0.09, 0.05, 0.01], 0.04), member(
        [0.02, 0.09, 0.05, 0.05], 0.06)
    committee = Committee((a, b, c))
    states, params = np.zeros((4, STATE_DIM)), np.zeros((4, 4))
    assert [m.precondition(*pair, states, params).tolist() for m in (a, b, c)] == [
        [True, False, True, True], [True, False, False, True], [True, False, True, True]]
    assert committee.precondition(*pair, states, params).tolist() == [False, False, True, False]
    assert Committee((a, member([0.05, 0.01, 0.01, 0.05], 0.04))).precondition(
        *pair, states, params).tolist() == [True, True, False, True]
    # a pair some member has no MDE for is trusted everywhere, as in an MDE set
    assert committee.precondition("lift-and-drop", "simulator", states, params).tolist() == [True] * 4
    with pytest.raises(ValueError, match="at least 2"):
        Committee((a,))
    with pytest.raises(ValueError, match="one task"):
        Committee((a, MDESet(task="rod-in-drawer", mdes={}, dmax={})))


@pytest.mark.parametrize("what", ["pair directory", "meta.json", "weights"])
def test_links_out_of_an_mde_set_are_refused(tmp_path, what):
    import os
    import shutil

    root = tmp_path / "MDES"
    elsewhere = tmp_path / "elsewhere"
    d = write_hand_mde(root, "pick", "simulator", ["rod-in-box"])
    write_hand_mde(elsewhere, "lift-and-drop", "simulator", ["rod-in-box"])
    if what == "pair directory":  # a pair that resolves outside the set
        os.symlink(elsewhere / "lift-and-drop__simulator", root / "lift-and-drop__simulator")
        load = lambda: MDESet.load(root, "rod-in-box", complete=False)  # noqa: E731
    else:
        name = "meta.json" if what == "meta.json" else "weights.safetensors"
        shutil.move(d / name, elsewhere / name)
        os.symlink(elsewhere / name, d / name)
        load = lambda: MDE.load(d)  # noqa: E731
    with pytest.raises(MDELoadError, match="symbolic link") as e:
        load()
    assert "\n" not in str(e.value)


def test_a_stray_empty_task_folder_does_not_hide_pooled_mdes(tmp_path):
    write_hand_mde(tmp_path, "pick", "simulator", ["rod-in-box", "rod-in-drawer"])
    (tmp_path / "rod-in-box").mkdir()
    assert task_mdes_dir(tmp_path, "rod-in-box") == tmp_path
    assert MDESet.load(tmp_path, "rod-in-drawer", complete=False).dmax


def test_pooled_and_per_task_mdes_side_by_side_are_refused(tmp_path):
    write_hand_mde(tmp_path, "pick", "simulator", ["rod-in-box", "rod-in-drawer"])
    write_hand_mde(tmp_path / "rod-in-box", "pick", "simulator", ["rod-in-box"])
    with pytest.raises(MDELoadError, match="side by side"):
        task_mdes_dir(tmp_path, "rod-in-box")


def test_an_mde_directory_that_is_a_file_says_so(tmp_path):
    (tmp_path / "mdes").write_text("")
    with pytest.raises(MDELoadError, match="is a file"):
        task_mdes_dir(tmp_path / "mdes", "rod-in-box")


def test_evaluated_methods_are_each_given_once_a_rotation_may_repeat():
    from planner.methods import MethodError, check_methods

    with pytest.raises(MethodError, match="more than once"):
        check_methods(["ours", "ours"], "--methods", unique=True)
    assert check_methods(["ours", "ours", "random-model"], "collect.methods") == ("ours", "ours", "random-model")
    assert check_methods(["ours", "random-model"], "--methods", unique=True) == ("ours", "random-model")
    for bad, words in (("ours", "give a list of methods, e.g. ['ours'], not str 'ours'"),
                       (3, "give a list of methods, e.g. [3], not int 3"), ((), "no methods given"),
                       (["ours", "best"], "unknown method 'best'")):
        with pytest.raises(MethodError, match=re.escape(f"collect.methods: {words}")):
            check_methods(bad, "collect.methods")
    with pytest.raises(MethodError, match="^unknown method 'best'"):  # no key to name: the caller's error does
        check_methods(["best"], None)


def test_a_per_task_set_is_found_under_its_task_and_a_missing_task_is_named(tmp_path):
    write_hand_mde(tmp_path / "rod-in-box", "pick", "simulator", ["rod-in-box"])
    assert task_mdes_dir(tmp_path, "rod-in-box") == tmp_path / "rod-in-box"
    assert MDESet.load(tmp_path, "rod-in-box", complete=False).dmax == {("pick", "simulator"): 0.03}
    with pytest.raises(MDELoadError, match="per task for rod-in-box only, not rod-in-drawer"):
        task_mdes_dir(tmp_path, "rod-in-drawer")

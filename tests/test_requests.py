"""The requests the commands fill (collect, eval, rounds, import/export, view) are declared schemas:
a refusal is one line naming the option, whether the request is made or replaced, and what their
own checks raise keeps its type."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from pipeline.bags.exporter import ExportRequest
from pipeline.bags.importer import ImportRequest
from pipeline.collect.runner import CollectRequest
from pipeline.evaluate.runner import EvalRequest
from pipeline.recipe import parse_recipe
from pipeline.rounds import RoundsPlan
from pipeline.runs.manifest import RunError
from pipeline.view.rerun import ViewRequest
from planner.errors import UserError
from planner.mde import MDELoadError

TASK = "rod-in-box"
RUN = Path("/nonexistent/run")


def _collect(**given):
    return CollectRequest(**{"run_dir": RUN, "task": TASK, "episodes": 2, **given})


@pytest.mark.parametrize("given, line", [
    ({"episodes": 0}, "--episodes: Input should be greater than or equal to 1 (got 0)"),
    ({"episodes": 10**7 + 1}, "--episodes: Input should be less than or equal to 10000000 (got 10000001)"),
    ({"episodes": True}, "--episodes: Input should be a valid integer (got True)"),
    ({"episodes": 2.0}, "--episodes: Input should be a valid integer (got 2.0)"),
    ({"seed": -1}, "--seed: Input should be greater than or equal to 0 (got -1)"),
    ({"workers": 0}, "--workers: Input should be greater than or equal to 1 (got 0)"),
    ({"sim_workers": 0}, "--sim-workers: Input should be greater than or equal to 1 (got 0)"),
    ({"task": "rod-in-cup"}, "--task: unknown task; expected one of rod-in-box, rod-in-drawer (got 'rod-in-cup')"),
    ({"executor": "dask"}, "--executor: unknown executor; expected one of local, ray (got 'dask')"),
    ({"run_dir": 3}, "--out: Input is not a valid path for <class 'pathlib.Path'> (got 3)"),
    ({"rotation": "ours"}, "--rotation: give a list of methods, e.g. ['ours'], not str 'ours' (got 'ours')"),
    ({"explore_band": float("nan")}, "--explore-band: Input should be a finite number (got nan)"),
    ({"explore": "seek"}, "--explore: unknown exploration rule; expected one of widen, boundary, disagreement "
                          "(got 'seek')"),
    ({"first_index": -1}, "--first-index: Input should be greater than or equal to 0 (got -1)"),
    ({"surprise": 1}, "--surprise: unknown key (misspelt, or not read by this version) (got 1)"),
])
def test_a_collect_request_refuses_a_bad_argument_in_one_line_naming_it(given, line):
    with pytest.raises(UserError) as e:
        _collect(**given)
    assert str(e.value) == line and type(e.value) is UserError


@pytest.mark.parametrize("method", ["ours", "one-queue"])
def test_a_rotation_with_a_method_of_learned_preconditions_needs_mdes(method):
    with pytest.raises(UserError) as e:
        _collect(rotation=("simulator-only", method))
    assert str(e.value) == (f"the planning modes in rotation include {method}, which plans with learned MDEs; give "
                            f"--mdes, or leave {method} out of the recipe's collect.methods")
    assert _collect(rotation=("simulator-only", method), mdes_dir=MDES).methods == ("simulator-only", method)


def test_a_replaced_request_is_checked_again():
    req = _collect()
    with pytest.raises(UserError, match=r"^--episodes: Input should be greater than or equal to 1 \(got 0\)$"):
        dataclasses.replace(req, episodes=0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        req.episodes = 0  # frozen: what identity() and spec() read cannot change after the check


def test_what_a_requests_own_checks_raise_keeps_its_type(tmp_path):
    a_file = tmp_path / "run"
    a_file.write_text("")
    with pytest.raises(RunError, match="is a file, not a run directory"):
        _collect(run_dir=a_file)
    with pytest.raises(UserError, match=r"^--ray-address h:1 needs --executor ray"):
        _collect(ray_address="h:1")


def test_a_collect_request_takes_strings_as_paths_and_lists_as_tuples(tmp_path):
    members = [tmp_path / "seed_1", tmp_path / "seed_2"]
    for d in (tmp_path / "mdes", *members):
        d.mkdir()
    req = _collect(run_dir=str(RUN), mdes_dir=str(tmp_path / "mdes"), committee=[str(d) for d in members],
                   explore="disagreement", rotation=["ours", "ours", "random-model"])
    assert req.run_dir == RUN and req.mdes_dir == tmp_path / "mdes" and req.committee == tuple(members)
    assert req.methods == ("ours", "ours", "random-model")  # a rotation may repeat a mode to weight it


def test_an_eval_request_checks_its_arguments_before_its_mde_set(tmp_path):
    def refused(**given) -> str:
        with pytest.raises(UserError) as e:
            EvalRequest(**{"task": TASK, "mdes_dir": tmp_path / "none", "trials": 2, "out": tmp_path / "e", **given})
        return str(e.value)

    assert refused(trials=0) == "--trials: Input should be greater than or equal to 1 (got 0)"
    assert refused(methods=("ours", "ours")) == "--methods: 'ours' is given more than once (got ('ours', 'ours'))"
    assert refused(methods=()).startswith("--methods: no methods given")
    assert refused(mdes_dir=3) == "--mdes: Input is not a valid path for <class 'pathlib.Path'> (got 3)"
    assert refused(mdes_dir=None).startswith("--mdes: ours and one-queue plan with learned preconditions")
    with pytest.raises(MDELoadError, match="MDE directory .*none not found"):  # the fields pass: then the set
        EvalRequest(task=TASK, mdes_dir=tmp_path / "none", trials=2, out=tmp_path / "e")


def test_the_other_requests_declare_their_arguments(tmp_path):
    with pytest.raises(UserError, match=r"^--rounds: Input should be greater than or equal to 1 \(got 0\)$"):
        RoundsPlan(parse_recipe({}, "r.toml"), tmp_path, 0)
    with pytest.raises(UserError, match=r"^--rounds: Input should be a valid integer \(got True\)$"):
        RoundsPlan(parse_recipe({}, "r.toml"), tmp_path, True)
    with pytest.raises(UserError, match=r"^BAG: Tuple should have at least 1 item"):
        ImportRequest((), tmp_path / "m.toml", tmp_path / "run")
    with pytest.raises(UserError, match=r"^--append: Input should be a valid boolean"):
        ImportRequest((tmp_path,), tmp_path / "m.toml", tmp_path / "run", append="yes")
    with pytest.raises(UserError, match=r"none does not exist; give a run directory"):
        ExportRequest(tmp_path / "none", tmp_path / "bag")
    with pytest.raises(UserError, match=r"^--spawn: Input should be a valid boolean"):
        ViewRequest(tmp_path, spawn=1)


MDES = Path(__file__).parent  # any existing directory: these requests are planned, never collected


def _plan(rotation: tuple[str, ...], n: int = 12, **given) -> list[tuple[int, str, float]]:
    req = _collect(rotation=rotation, episodes=n, explore_band=0.5, round=1, mdes_dir=MDES, **given)
    return [(s.index, s.method, s.explore_band) for s in map(req.spec, req.indices)]


def test_every_other_turn_of_ours_explores_counted_over_the_rotation():
    ours = [i for i, m, _ in _plan(("ours", "random-model", "ours")) if m == "ours"]
    explores = [i for i, _, band in _plan(("ours", "random-model", "ours")) if band]
    assert ours == [0, 2, 3, 5, 6, 8, 9, 11] and explores == [2, 5, 8, 11]  # ours' turns 1, 3, 5, 7
    assert [i for i, _, band in _plan(("random-model", "ours")) if band] == [3, 7, 11]
    assert [i for i, _, band in _plan(("ours",), 6) if band] == [1, 3, 5]
    assert {band for *_, band in _plan(("ours",), 6)} == {0.0, 0.5}  # the band itself, only when exploring
    assert not any(band for *_, band in _plan(("simulator-only", "random-model")))


def test_a_later_rounds_episodes_are_numbered_and_seeded_as_one_shot_collections(tmp_path):
    one_shot = _collect(episodes=7)
    later = _collect(episodes=3, first_index=4, round=1)
    assert list(later.indices) == [4, 5, 6]
    for i in later.indices:
        a, b = one_shot.spec(i), later.spec(i)
        assert (a.index, a.seed, a.method) == (b.index, b.seed, b.method)
    assert len({one_shot.spec(i).seed for i in one_shot.indices}) == 7
    assert _collect(seed=1).spec(0).seed != one_shot.spec(0).seed


def test_identity_holds_what_fixes_the_episodes(tmp_path):
    base = _collect().identity()
    assert set(base) == {"task", "seed", "methods", "planner", "mdes"} and base["mdes"] is None
    assert base["methods"] == ["simulator-only", "analytical-only", "random-model"]
    (tmp_path / "mdes").mkdir()
    with_mdes = _collect(mdes_dir=tmp_path / "mdes").identity()
    assert with_mdes["methods"][-1] == "ours" and with_mdes["mdes"] == str((tmp_path / "mdes").resolve())
    rounds = _collect(round=2, first_index=5, explore_band=0.25).identity()
    assert {k: rounds[k] for k in ("round", "first_index", "explore_band")} == {
        "round": 2, "first_index": 5, "explore_band": 0.25}
    assert "explore" not in rounds and _collect(round=2, explore="boundary").identity()["explore"] == "boundary"
    assert _collect(explore="boundary").identity() == base  # outside rounds no rule is recorded


def test_only_an_episode_file_of_the_run_can_be_adopted(tmp_path):
    from pipeline.collect.runner import _adopted

    req = _collect(episodes=3, first_index=2)
    for name in ("episode_000001.mcap", "episode_000005.mcap", "notes.mcap", "episode_x.mcap"):
        assert _adopted(req, tmp_path / name) is None  # no file is read for these


def test_the_collect_summary_counts_the_run():
    from pipeline.collect.runner import CollectSummary
    from pipeline.runs.run_dir import Verification

    entries = [{"episode": i, "n_transitions": 2, "skills": ["Pick", "LiftAndDrop"], "planner": m,
                "plan_found": i != 2, "goal_reached": i == 0} for i, m in enumerate(["ours", "ours", "random-model"])]
    rows = dict(CollectSummary(RUN, Verification(good=entries[:1], broken=["x"], adopted=[]), entries[1:],
                               entries).rows())
    assert rows["episodes"] == "3 (2 collected now, 1 verified)"
    assert (rows["broken files moved aside"], rows["unlisted files adopted"]) == ("1", "0")
    assert rows["transitions"] == "6" and rows["transitions per skill"] == "LiftAndDrop 3, Pick 3"
    assert (rows["plan found"], rows["goal reached"]) == ("2/3", "1/3")
    assert rows["planning modes"] == "ours 2, random-model 1"
    assert dict(CollectSummary(RUN, Verification(), [], []).rows())["transitions per skill"] == "-"


def test_a_learning_curve_request_reads_its_comma_separated_options(tmp_path):
    from pipeline.curve import CurveRequest, curve_points

    rec = parse_recipe({"collect": {"episodes": {"rod-in-box": 12}}}, "r.toml")
    req = CurveRequest(rec, tmp_path, " 1, 0.5,0.25 ,", "ours, simulator-only")
    assert req.fractions == (1.0, 0.5, 0.25) and req.methods == ("ours", "simulator-only")
    assert [p.episodes for p in curve_points(rec, req.fractions)] == [{"rod-in-box": 3}, {"rod-in-box": 6},
                                                                     {"rod-in-box": 12}]

    def refused(fractions="1", methods="ours") -> str:
        with pytest.raises(UserError) as e:
            CurveRequest(rec, tmp_path, fractions, methods)
        return str(e.value)

    assert refused("0,1") == "--fractions: Input should be greater than 0 (got '0')"
    assert refused("1,1.01").startswith("--fractions: Input should be less than or equal to 1 (got '1.01')")
    assert refused("half") == "--fractions: 'half' is not a number (got 'half')"
    assert refused("nan") == "--fractions: Input should be a finite number (got nan)"
    # 12 episodes: 0.5 and 0.52 both take 6, any share up to 0.21 takes the 2 every point needs
    assert refused("0.5,0.52") == ("--fractions: 0.52 and 0.5 both give size_6 (episodes per task, at least 2): the "
                                   "same point would be trained and evaluated twice; give shares further apart")
    assert refused("0.1,0.2,1").startswith("--fractions: 0.2 and 0.1 both give size_2 ")
    assert refused("0.5,1,0.5").startswith("--fractions: 0.5 is given twice (episodes per task")
    assert refused(",") == "--fractions: no shares given, e.g. 0.5,1 (got ',')"
    assert refused(methods="ours,ours") == "--methods: 'ours' is given more than once (got ['ours', 'ours'])"
    assert refused(methods="oracle").startswith("--methods: unknown method 'oracle'")


def test_a_plan_request_declares_the_method_and_the_simulator_workers(monkeypatch):
    import os

    from pipeline.commands.plan import PlanRequest
    from planner.domain import PlannerSettings

    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    assert PlanRequest(TASK, 3, "random-model", PlannerSettings()).method == "random-model"
    with pytest.raises(UserError, match=r"^--method: unknown method 'psychic'; choose one of ours, "):
        PlanRequest(TASK, 3, "psychic", PlannerSettings())
    with pytest.raises(UserError, match=r"^--seed: Input should be greater than or equal to 0 \(got -1\)$"):
        PlanRequest(TASK, -1, "ours", PlannerSettings())
    with pytest.raises(UserError, match=r"^--sim-workers 3: more busy processes than the 2 cores; keep it at most 2$"):
        PlanRequest(TASK, 3, "ours", PlannerSettings(), sim_workers=3)
    assert PlanRequest(TASK, 3, "one-queue", PlannerSettings(), Path("M")).mdes == Path("M")
    assert PlanRequest(TASK, 3, "random-model", PlannerSettings(), sim_workers=2).sim_workers == 2
    with pytest.raises(UserError, match=r"^--sim-workers 2: analytical-only plans without the simulator; leave "
                                        r"--sim-workers out$"):
        PlanRequest(TASK, 3, "analytical-only", PlannerSettings(), sim_workers=2)
    for method in ("simulator-only", "analytical-only", "random-model"):  # MDEs it would ignore
        with pytest.raises(UserError, match=rf"^--mdes M: {method} plans without learned preconditions; give --mdes "
                                            r"with ours or one-queue$"):
            PlanRequest(TASK, 3, method, PlannerSettings(), Path("M"))


def test_a_world_run_request_reads_a_skills_parameters_from_its_option():
    from pipeline.commands.world import WorldRunRequest
    from planner.skills import SkillError

    req = WorldRunRequest(TASK, 0, "pick", " 0.5, 0.1,0.0115 ,1.57")
    assert (req.skill, req.params) == ("pick", (0.5, 0.1, 0.0115, 1.57))
    assert WorldRunRequest(TASK, 0).skill is None  # the reference plan

    def refused(skill, params, error=UserError) -> str:
        with pytest.raises(error) as e:
            WorldRunRequest(TASK, 0, skill, params)
        return str(e.value)

    assert refused("jump", "1,2") == ("--skill: unknown skill; expected one of pick, lift-and-drop, open-drawer "
                                      "(got 'jump')")
    assert refused("pick", "0.5,0.1,x,1") == "--params: 'x' is not a number (got 'x')"
    assert refused("pick", "0.5,0.1,inf,1") == "--params: Input should be a finite number (got inf)"
    assert refused("pick", "0.5,0.1,0.0115", SkillError) == "pick takes 4 parameters (x, y, z, yaw), got 3"
    assert refused("pick", None, SkillError) == refused(None, "1,2", SkillError) == "--skill and --params go together"

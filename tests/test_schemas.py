"""The declared file schemas at their bounds (the run format's and an MDE's meta.json): each declared
limit accepts its edge value and refuses the one past it, and strict records take no text for a number."""

from __future__ import annotations

import pytest
from pydantic import TypeAdapter, ValidationError

from pipeline.runs.schemas import (
    MAX_EPISODE, MAX_TRIALS, BagFile, CurveRow, DatasetParameters, EpisodeCount, EpisodeMetadata, EvalTask, ManifestLine,
    PlanStats, RoundInfo, RunInfo, TrialCount, TrialLine, check_relative_file, episode_file,
)
from planner.constants import SCHEMA_VERSION
from planner.mde_meta import MAX_ABS_DMAX, MAX_HIDDEN, MAX_LAYERS, MAX_STD, MIN_STD, Architecture, MDEMeta, Stats

LINE = {"episode": 3, "file": episode_file(3), "task": "rod-in-box", "seed": 0, "planner": "ours",
        "n_transitions": 0, "plan_found": True, "goal_reached": False, "sha256": "a" * 64}
META = {"schema_version": SCHEMA_VERSION, "n_frames": 0, "n_transitions": 0}
ROW = {"episodes": {"rod-in-box": 4}, "total_episodes": 4, "task": "rod-in-box", "method": "ours", "trials": 2,
       "successes": 1, "success_rate": 0.5, "success_ci95": [0.1, 0.9], "trusted_and_wrong_rate": None,
       "planning_time_s_median": 0.2}
EVAL_TASK = {"seed": 1, "planner": {}, "mdes_digest": "b" * 64}
NET = {"in_dim": 1, "hidden": 64, "layers": 2, "activation": "relu"}
STATS = {"mean": [0.0, 0.0], "std": [1.0, 1.0]}
TRIAL = {"task": "rod-in-box", "method": "ours", "seed": 0, "plan_found": False, "goal_reached": False,
         "planning_time_s": 0.0, "model_evals": {}, "plan": [], "executed": []}

# (schema, a valid record, field, the edge value it accepts, the value past it it refuses)
BOUNDS = [
    (ManifestLine, LINE, "planner", "x", ""),
    (ManifestLine, LINE, "n_transitions", 0, -1),
    (ManifestLine, LINE, "seed", 0, -1),
    (ManifestLine, LINE, "source_bag", "r", ""),
    (ManifestLine, {**LINE, "episode": MAX_EPISODE - 1, "file": episode_file(MAX_EPISODE - 1)}, "episode",
     MAX_EPISODE - 1, -1),
    (EpisodeMetadata, META, "seed", 0, -1),
    (EpisodeMetadata, META, "episode", 0, -1),
    (EpisodeMetadata, META, "episode", MAX_EPISODE - 1, MAX_EPISODE),
    (EpisodeMetadata, META, "planner", "x", ""),
    (EpisodeMetadata, META, "n_frames", 0, -1),
    (PlanStats, {"stop_reason": "goal", "stats": {"planning_time_s": 0.0}}, "stop_reason", "g", ""),
    (TrialLine, TRIAL, "seed", 0, -1),
    (TrialLine, TRIAL, "trial", 0, -1),
    (DatasetParameters, {"deviation": "paper", "seed": 0, "n_noise": 0}, "n_noise", 0, -1),
    (DatasetParameters, {"deviation": "paper", "seed": 0, "n_noise": 0}, "seed", 0, -1),
    (EvalTask, EVAL_TASK, "seed", 0, -1),
    (BagFile, {"path": "a.mcap"}, "path", "a", ""),
    (Architecture, NET, "in_dim", 1, 0),
    (Architecture, NET, "hidden", 1, 0),
    (Architecture, NET, "hidden", MAX_HIDDEN, MAX_HIDDEN + 1),
    (Architecture, NET, "layers", 1, 0),
    (Architecture, NET, "layers", MAX_LAYERS, MAX_LAYERS + 1),
    (Stats, STATS, "std", [MIN_STD, MAX_STD], [MIN_STD / 2, 1.0]),
    (Stats, STATS, "std", [MIN_STD, MAX_STD], [1.0, MAX_STD * 2]),
    (CurveRow, ROW, "success_ci95", [0.1, 0.9], [0.1, 0.5, 0.9]),
    (CurveRow, ROW, "success_ci95", [0.1, 0.9], [0.5]),
    (CurveRow, ROW, "trusted_and_wrong_ci95", [0.0, 0.2], [0.0, 0.1, 0.2]),
    (CurveRow, ROW, "trusted_and_wrong_ci95", [0.0, 0.2], [0.1]),
]


@pytest.mark.parametrize(("schema", "record", "field", "edge", "past"), BOUNDS,
                         ids=[f"{s.__name__}.{f}={past!r}" for s, _, f, _, past in BOUNDS])
def test_each_limit_accepts_its_edge_and_refuses_the_value_past_it(schema, record, field, edge, past):
    assert getattr(schema.model_validate({**record, field: edge}), field) == edge
    with pytest.raises(ValidationError) as e:
        schema.model_validate({**record, field: past})
    assert e.value.errors()[0]["loc"][0] == field


@pytest.mark.parametrize(("schema", "record", "field", "text"), [
    (EpisodeMetadata, META, "n_frames", "3"),
    (PlanStats, {"stop_reason": "goal", "stats": {"planning_time_s": 0.0}}, "stats", {"planning_time_s": "0.5"}),
    (RunInfo, {"schema_version": SCHEMA_VERSION, "task": "rod-in-box"}, "seed", "2"),
    (ManifestLine, LINE, "plan_found", "true"),
    (EvalTask, EVAL_TASK, "seed", "1"),
])
def test_strict_records_take_no_text_for_a_number_or_a_flag(schema, record, field, text):
    schema.model_validate(record)
    with pytest.raises(ValidationError):
        schema.model_validate({**record, field: text})


def test_an_episode_of_another_state_layout_is_refused():
    from planner.state import layout

    assert EpisodeMetadata.model_validate({**META, "state_layout": layout()}).state_layout == layout()
    reordered = {**layout(), "fields": list(reversed(layout()["fields"]))}
    with pytest.raises(ValidationError, match="not the state layout this version reads"):
        EpisodeMetadata.model_validate({**META, "state_layout": reordered})


def test_a_runs_planning_modes_and_planner_settings_are_checked_as_collect_takes_them():
    run = {"schema_version": SCHEMA_VERSION, "task": "rod-in-box", "seed": 0, "methods": ["simulator-only", "ours"],
           "planner": {"timeout_s": float("inf"), "max_expansions": 100, "params_per_skill": 5, "drop_yaw_spread": 0.1},
           "mdes": None}
    assert RunInfo.model_validate(run).planner.timeout_s == float("inf")
    assert RunInfo.model_validate({k: v for k, v in run.items() if k not in ("methods", "planner")}).planner is None
    for field, bad, where in [("planner", {**run["planner"], "timeout_s": -1}, ("planner", "timeout_s")),
                              ("planner", {**run["planner"], "guess": 1}, ("planner", "guess")),
                              ("methods", ["simulator-only", "oracle"], ("methods", 1))]:
        with pytest.raises(ValidationError) as e:
            RunInfo.model_validate({**run, field: bad})
        assert e.value.errors()[0]["loc"] == where


def test_a_manifest_line_is_not_salvaged_unless_it_says_so_and_names_only_its_own_file():
    assert ManifestLine.model_validate(LINE).salvaged is False
    for bad in ("episodes/a\\b.mcap", "episodes/a\x00.mcap", "/episodes/a.mcap", "episodes/../a.mcap",
                "episodes/a/b.mcap", "other/a.mcap", "episodes/a.txt"):
        with pytest.raises(ValueError, match="must be a relative path episodes/<name>.mcap inside the run"):
            check_relative_file(bad)
    assert check_relative_file("episodes/a.mcap") == "episodes/a.mcap"
    with pytest.raises(ValidationError, match="episode 3 must be in episodes/episode_000003.mcap"):
        ManifestLine.model_validate({**LINE, "file": episode_file(4)})


@pytest.mark.parametrize(("count", "top"), [(EpisodeCount, MAX_EPISODE), (TrialCount, MAX_TRIALS)])
def test_episode_and_trial_counts_run_from_one_to_ten_million(count, top):
    counts = TypeAdapter(count)
    assert counts.validate_python(1) == 1 and counts.validate_python(top) == top == 10**7
    for bad in (0, top + 1):
        with pytest.raises(ValidationError):
            counts.validate_python(bad)


def test_a_round_file_holds_rows_of_its_own_round_and_budget_only():
    row = {**ROW, "collection": "rounds", "round": 1}
    info = {"round": 1, "episodes": {"rod-in-box": 4}, "splits": {"train": ["a"], "val": ["b"]}, "rows": [row]}
    RoundInfo.model_validate(info)
    for other in ({"round": 0}, {"episodes": {"rod-in-box": 3}}):
        with pytest.raises(ValidationError, match="a row of round .* episodes in round 1's file"):
            RoundInfo.model_validate({**info, "rows": [{**row, **other}]})
    with pytest.raises(ValidationError, match="episode 'a' is in both the train and the val split"):
        RoundInfo.model_validate({**info, "splits": {"train": ["a"], "val": ["a"]}})


def test_an_mde_threshold_lies_within_a_hundred_metres_either_way_and_its_architecture_is_strict(tmp_path):
    import json

    from mde_helpers import write_hand_mde

    meta = json.loads((write_hand_mde(tmp_path, "pick", "simulator", ["rod-in-box"]) / "meta.json").read_text())
    for edge in (-MAX_ABS_DMAX, MAX_ABS_DMAX):
        assert MDEMeta.model_validate({**meta, "dmax": {"rod-in-box": edge}}).dmax == {"rod-in-box": edge}
    for past in (-MAX_ABS_DMAX - 1, MAX_ABS_DMAX + 1):
        with pytest.raises(ValidationError):
            MDEMeta.model_validate({**meta, "dmax": {"rod-in-box": past}})
    with pytest.raises(ValidationError):
        Architecture.model_validate({**NET, "hidden": "64"})

"""Mutation check of the core modules: flip one operator or constant at a time and see whether the
module's fast unit tests notice.

    ./run nice -n 10 python benchmarks/mutation.py                 # every module below
    ./run python benchmarks/mutation.py --module planner/search.py --list   # the mutants only
    ./run python benchmarks/mutation.py --json mutation.json        # also write the outcomes

Each mutant is written into a private copy of the project (the checkout is never touched) and the
module's tests (files or node ids) run there with `pytest -x` under a timeout. A mutant is *killed*
when the tests fail (or time out: listed apart, since a loaded machine can slow a surviving mutant
past the timeout), *survives* when they pass. Mutations, applied to the module's AST:

- arithmetic  + <-> -, * <-> /, // -> /, % -> //, ** -> *  (also in augmented assignments)
- comparison  < <-> <=, > <-> >=, == <-> !=, in <-> not in, is <-> is not
- boolean     and <-> or, `not x` -> x, `-x` -> x
- constants   an int n -> n + 1, a float x -> x + 1 (0.5 -> 1.5), True <-> False
- calls       min <-> max

Docstrings, strings, annotations and `raise` statements (their messages) are left alone, and so is the
size in `reshape(-1)`, since numpy reads every negative size alike.
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from arguments import indices, new_file, seconds  # benchmarks/ is on the path when a script runs

ROOT = Path(__file__).resolve().parents[1]

# module -> its fast unit tests: files, or pytest node ids (file::test) where a file holds slow tests too
MODULES: dict[str, tuple[str, ...]] = {  # the quick hand-worked files first: most mutants die there
    "planner/search.py": ("tests/test_search_keys.py", "tests/test_search.py"),
    "planner/mde.py": ("tests/test_mde_checks.py", "tests/test_mde.py"),
    "planner/deviation.py": ("tests/test_supports_hand.py", "tests/test_deviation_hand.py", "tests/test_deviation.py",
                             "tests/test_models.py"),
    "pipeline/evaluate/results.py": ("tests/test_results.py",),
    "pipeline/augment/splits.py": ("tests/test_splits.py", "tests/test_augment.py"),
    "pipeline/train/dmax.py": ("tests/test_dmax.py", "tests/test_mde_checks.py"),
    "pipeline/train/loss.py": ("tests/test_loss.py",),
    "pipeline/evaluate/compare.py": ("tests/test_compare.py",),
    "pipeline/commands/compare.py": ("tests/test_compare.py",),
    "pipeline/augment/augment.py": ("tests/test_augment.py",),
    "pipeline/recipe.py": ("tests/test_recipe.py", "tests/test_config_bounds.py"),
    "pipeline/bags/mapping.py": ("tests/test_bags.py",),
    "pipeline/collect/runner.py": ("tests/test_requests.py",),
    "planner/schema.py": ("tests/test_schema.py", "tests/test_requests.py"),
    "pipeline/runs/checker.py": ("tests/test_episode_io.py", "tests/test_door.py"),
    "pipeline/runs/content.py": ("tests/test_door.py", "tests/test_episode_io.py"),
    "pipeline/augment/runs.py": ("tests/test_door.py", "tests/test_fuzz_door.py"),
    "pipeline/runs/manifest.py": ("tests/test_door.py", "tests/test_fuzz_door.py"),
    "pipeline/runs/kinds.py": ("tests/test_door.py", "tests/test_cli_errors.py", "tests/test_out_dir.py"),
    "pipeline/doctor.py": (  # the doctor tests of a real collection (tests/test_collect.py), not the whole file
        "tests/test_door.py", "tests/test_collect.py::test_doctor_run_level_findings",
        "tests/test_collect.py::test_doctor_names_what_is_wrong_with_run_json",
        "tests/test_collect.py::test_inspect_and_doctor_report_damaged_files"),
    "planner/skills.py": ("tests/test_skills.py",),
    "planner/planning.py": ("tests/test_planning.py",),
    "planner/models/analytical.py": ("tests/test_models.py",),
    "planner/features.py": ("tests/test_augment.py", "tests/test_mde.py"),
    "pipeline/augment/tables.py": ("tests/test_augment.py", "tests/test_train.py"),
    "pipeline/train/trainer.py": ("tests/test_train.py", "tests/test_mde.py",
                                  "tests/test_train_per_task.py::test_each_task_trains_its_own_mdes_on_its_own_rows",
                                  "tests/test_train_per_task.py::test_one_layout_per_mde_directory"),
    "planner/geometry.py": ("tests/test_geometry.py", "tests/test_skills.py", "tests/test_models.py",
                            "tests/test_supports_hand.py"),
    "planner/state.py": ("tests/test_state.py", "tests/test_skills.py", "tests/test_models.py", "tests/test_planning.py"),
    "planner/domain.py": ("tests/test_planning.py", "tests/test_search.py", "tests/test_config_bounds.py"),
    "pipeline/runs/codec.py": ("tests/test_episode_io.py",),
    "planner/world/judge.py": ("tests/test_goal_judge.py",),
    "planner/tasks.py": ("tests/test_tasks.py", "tests/test_skills.py"),
    "planner/world/profile.py": ("tests/test_profile.py",),
    "planner/world/sync.py": ("tests/test_sync.py",),
    "pipeline/rounds.py": (  # the rounds' plan and report by hand, not the end-to-end rounds of tests/test_rounds.py
        "tests/test_round_report.py", "tests/test_requests.py",
        "tests/test_rounds.py::test_round_sizes_split_the_budget_evenly_earlier_rounds_larger",
        "tests/test_rounds.py::test_the_exploration_rule_is_checked_and_recorded_only_when_not_the_default",
        "tests/test_rounds.py::test_exploration_by_disagreement_needs_a_committee_and_gives_it_to_the_exploring_episodes",
        "tests/test_rounds.py::test_later_rounds_may_keep_baselines_beside_ours_and_ours_explores_every_other_turn",
        "tests/test_rounds.py::test_the_paper_rounds_recipe_is_the_paper_budget_in_three_rounds_with_a_baseline_kept_in_the_drawer"),
    "pipeline/round_labels.py": ("tests/test_round_report.py",),
    "pipeline/curve.py": ("tests/test_round_report.py", "tests/test_requests.py"),
    "pipeline/evaluate/report.py": ("tests/test_results.py",),
    "pipeline/atomic.py": ("tests/test_atomic.py",),
    "pipeline/runs/trials.py": ("tests/test_results.py", "tests/test_door_eval.py", "tests/test_door_files.py"),
    "pipeline/sole_writer.py": ("tests/test_sole_writer.py",),
    "pipeline/runs/salvage.py": ("tests/test_episode_io.py", "tests/test_door.py"),
    "pipeline/runs/reader.py": ("tests/test_episode_io.py", "tests/test_door.py"),
    "pipeline/runs/writer.py": ("tests/test_episode_io.py",),
    "pipeline/runs/settings.py": ("tests/test_settings.py",),
    "pipeline/bags/spans.py": ("tests/test_bags.py",),
    "pipeline/bags/series.py": ("tests/test_bags.py",),
    "pipeline/bags/states.py": ("tests/test_bags.py",),
    "pipeline/runs/run_dir.py": ("tests/test_run_dir.py", "tests/test_door.py", "tests/test_fuzz_door.py",
                                 "tests/test_door_files.py"),
    "pipeline/runs/schemas.py": ("tests/test_schemas.py", "tests/test_door.py", "tests/test_fuzz_door.py",
                                 "tests/test_door_files.py", "tests/test_run_dir.py"),
    "planner/mde_meta.py": ("tests/test_schemas.py", "tests/test_mde_checks.py", "tests/test_results.py"),
    "planner/methods.py": ("tests/test_search.py", "tests/test_search_keys.py", "tests/test_mde_checks.py",
                           "tests/test_requests.py"),
    "pipeline/runs/format.py": ("tests/test_episode_io.py",),
    "pipeline/bags/reader.py": ("tests/test_bags.py",),
    "pipeline/bags/importer.py": ("tests/test_bags.py",),
    "pipeline/bags/exporter.py": ("tests/test_bags.py",),
    "pipeline/augment/source.py": ("tests/test_augment.py", "tests/test_door.py"),
    "pipeline/inspect.py": ("tests/test_inspect.py",),
    "pipeline/view/geometry.py": ("tests/test_view.py",),
    "pipeline/view/episode.py": ("tests/test_view.py",),
    "pipeline/view/search.py": ("tests/test_view.py",),
    "pipeline/view/sources.py": ("tests/test_view.py",),
    "pipeline/train/io.py": ("tests/test_train.py", "tests/test_mde.py"),
    "pipeline/train/config.py": ("tests/test_config_bounds.py",),
    "pipeline/augment/config.py": ("tests/test_config_bounds.py",),
    "pipeline/seeds.py": ("tests/test_results.py",),
    "pipeline/evaluate/runner.py": ("tests/test_results.py", "tests/test_door_eval.py"),
    "planner/digest.py": ("tests/test_digest.py",),
    "planner/pairs.py": ("tests/test_digest.py",),
    "pipeline/train/model.py": ("tests/test_train.py", "tests/test_mde.py"),
    "pipeline/reproduce.py": ("tests/test_reproduce_stages.py",),
    "pipeline/runs/table_schema.py": ("tests/test_train.py", "tests/test_augment.py", "tests/test_door.py"),
    "pipeline/bags/export_record.py": ("tests/test_bags.py",),
    "pipeline/commands/options.py": ("tests/test_out_dir.py", "tests/test_cli_errors.py", "tests/test_config_bounds.py",
                                     "tests/test_requests.py",
                                     "tests/test_reproduce_stages.py::test_a_stage_run_by_hand_on_a_recipe_takes_its_seed_as_reproduce_does",
                                     "tests/test_reproduce_stages.py::test_a_stage_run_by_hand_on_a_recipe_takes_its_budget_as_reproduce_does"),
    "pipeline/commands/progress.py": ("tests/test_progress.py",),
    "pipeline/evaluate/plots.py": ("tests/test_eval_plots.py",),
    "pipeline/view/rerun.py": ("tests/test_view.py",),
    "planner/models/sim_pool.py": ("tests/test_chunked_pool.py", "tests/test_sim_pool.py"),
    "planner/world/scene.py": ("tests/test_scene.py", "tests/test_sync.py", "tests/test_goal_judge.py"),
    "planner/world/world.py": tuple(f"tests/test_world.py::{t}" for t in (  # not the two whole reference plans
        "test_terminated_skills_meet_their_conditions", "test_same_seed_same_world_and_outcome",
        "test_observed_state_is_noisy_but_close", "test_world_profile_differs_from_model_profile",
        "test_frames_are_recorded_at_25_hz", "test_seed_must_be_an_integer",
        "test_a_start_replayed_under_another_seeds_physics_profile",
        "test_world_refuses_use_before_reset_and_after_close",
        "test_a_recorded_frame_shows_the_world_the_true_state_reads")),
    "pipeline/executors.py": ("tests/test_executors.py", "tests/test_sim_pool.py::test_sim_workers_bounds_follow_the_executor",
                              "tests/test_collect.py::test_ray_address_follows_rays_conventions",
                              "tests/test_door_faults.py::test_a_pool_hands_over_jobs_that_finish_after_an_interrupt",
                              "tests/test_door_faults.py::test_a_ctrl_c_inside_the_recording_still_hands_over_the_running_jobs",
                              "tests/test_door_faults.py::test_after_a_ctrl_c_no_job_starts_not_even_those_queued_for_the_workers",
                              "tests/test_door_faults.py::test_a_real_ctrl_c_while_a_result_is_recorded_waits_until_the_record_is_whole",
                              "tests/test_door_faults.py::test_recording_leaves_an_ignored_ctrl_c_ignored_and_runs_outside_the_main_thread"),
    "pipeline/evaluate/trial.py": ("tests/test_trial.py",),
    "planner/world/controller.py": ("tests/test_controller.py", "tests/test_sync.py"),
    "planner/reference_plan.py": ("tests/test_reference_plan.py",),
    "planner/models/simulator.py": ("tests/test_simulator.py",),
    "planner/models/sim_actors.py": ("tests/test_sim_actors.py",),
    "pipeline/cli.py": ("tests/test_cli_main.py",),
    "planner/models/sim_pools.py": ("tests/test_sim_pools.py",),
    "pipeline/train/plots.py": ("tests/test_train_plots.py",),
    "pipeline/commands/train.py": ("tests/test_train_per_task.py", "tests/test_door.py", "tests/test_reproduce_stages.py",
                                   "tests/test_cli_errors.py::test_train_patience_0_means_0_and_negative_epochs_are_refused"),
    "pipeline/collect/episode.py": ("tests/test_episode_spec.py",),
}

BINOPS = {ast.Add: ast.Sub, ast.Sub: ast.Add, ast.Mult: ast.Div, ast.Div: ast.Mult, ast.FloorDiv: ast.Div,
          ast.Mod: ast.FloorDiv, ast.Pow: ast.Mult}
CMPOPS = {ast.Lt: ast.LtE, ast.LtE: ast.Lt, ast.Gt: ast.GtE, ast.GtE: ast.Gt, ast.Eq: ast.NotEq,
          ast.NotEq: ast.Eq, ast.In: ast.NotIn, ast.NotIn: ast.In, ast.Is: ast.IsNot, ast.IsNot: ast.Is}
SYMBOL = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.FloorDiv: "//", ast.Mod: "%", ast.Pow: "**",
          ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">=", ast.Eq: "==", ast.NotEq: "!=", ast.In: "in",
          ast.NotIn: "not in", ast.Is: "is", ast.IsNot: "is not", ast.And: "and", ast.Or: "or"}


@dataclass
class Mutant:
    module: str
    index: int
    line: int
    description: str
    outcome: str = ""  # killed | survived | timeout | error
    seconds: float = 0.0


def _skipped_nodes(tree: ast.Module) -> set[int]:
    """ids of nodes (and their subtrees) that are never mutated."""
    skip: set[int] = set()

    def drop(node: ast.AST | None) -> None:
        if node is not None:
            skip.update(id(n) for n in ast.walk(node))

    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and body:
            first = body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) and isinstance(first.value.value, str):
                drop(first)
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            drop(node.returns)
            for a in node.args.args + node.args.kwonlyargs + node.args.posonlyargs:
                drop(a.annotation)
        if isinstance(node, ast.AnnAssign):
            drop(node.annotation)
        if isinstance(node, (ast.Raise, ast.JoinedStr, ast.ImportFrom, ast.Import)):
            drop(node)
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "__all__" for t in node.targets):
            drop(node)
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "reshape":
            for arg in node.args:  # numpy reads any negative size as "infer": -1 -> -2 is the same program
                if isinstance(arg, ast.UnaryOp) and isinstance(arg.op, ast.USub) and isinstance(arg.operand, ast.Constant):
                    drop(arg.operand)
    return skip


def _sites(tree: ast.Module) -> list[tuple[ast.AST, str, object]]:
    """(node, description, how) for every mutation point, in source order."""
    skip = _skipped_nodes(tree)
    out: list[tuple[ast.AST, str, object]] = []
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, (ast.BinOp, ast.AugAssign)) and type(node.op) in BINOPS:
            new = BINOPS[type(node.op)]
            out.append((node, f"{SYMBOL[type(node.op)]} -> {SYMBOL[new]}", ("op", new)))
        elif isinstance(node, ast.Compare):
            for i, op in enumerate(node.ops):
                new = CMPOPS[type(op)]
                out.append((node, f"{SYMBOL[type(op)]} -> {SYMBOL[new]}", ("cmp", i, new)))
        elif isinstance(node, ast.BoolOp):
            new = ast.Or if isinstance(node.op, ast.And) else ast.And
            out.append((node, f"{SYMBOL[type(node.op)]} -> {SYMBOL[new]}", ("op", new)))
        elif isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.Not, ast.USub)):
            out.append((node, "drop `not`" if isinstance(node.op, ast.Not) else "drop unary -", ("unary",)))
        elif isinstance(node, ast.Constant) and type(node.value) in (bool, int, float):
            v = node.value
            new = (not v) if isinstance(v, bool) else v + 1
            out.append((node, f"{v!r} -> {new!r}", ("const", new)))
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in ("min", "max"):
            new = "max" if node.func.id == "min" else "min"
            out.append((node, f"{node.func.id} -> {new}", ("call", new)))
    out.sort(key=lambda s: (getattr(s[0], "lineno", 0), getattr(s[0], "col_offset", 0), s[1]))
    return out


class _Apply(ast.NodeTransformer):
    def __init__(self, target: ast.AST, how: tuple) -> None:
        self.target, self.how = target, how

    def generic_visit(self, node: ast.AST) -> ast.AST:
        node = super().generic_visit(node)
        if node is not self.target:
            return node
        kind = self.how[0]
        if kind == "op":
            node.op = self.how[1]()
        elif kind == "cmp":
            node.ops[self.how[1]] = self.how[2]()
        elif kind == "unary":
            return node.operand
        elif kind == "const":
            node.value = self.how[1]
        elif kind == "call":
            node.func = ast.Name(id=self.how[1], ctx=ast.Load())
        return node


def mutants(module: str) -> list[tuple[Mutant, str]]:
    """Every mutant of a module with its source text."""
    source = (ROOT / module).read_text()
    out = []
    base = ast.parse(source)
    for i, (node, desc, how) in enumerate(_sites(base)):
        tree = ast.parse(source)
        target, _, _ = _sites(tree)[i]
        _Apply(target, how).visit(tree)
        ast.fix_missing_locations(tree)
        out.append((Mutant(module, i, getattr(node, "lineno", 0), desc), ast.unparse(tree)))
    return out


def _copy_project(dst: Path) -> None:
    # caches only: a pattern such as "runs" would also drop the pipeline.runs package
    ignore = shutil.ignore_patterns("__pycache__", ".pytest_cache", ".hypothesis", "*.egg-info")
    for name in ("planner", "pipeline", "tests", "datasets", "pyproject.toml", "benchmarks"):
        src = ROOT / name
        if src.is_dir():
            shutil.copytree(src, dst / name, ignore=ignore)
        elif src.is_file():
            shutil.copy2(src, dst / name)


def _pytest(copy_root: Path, tests: list[str], timeout: float) -> tuple[str, float]:
    env = dict(os.environ, PYTHONPATH=str(copy_root), PYTHONDONTWRITEBYTECODE="1")
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-n", "0", "-p", "no:cacheprovider", "--no-header", *tests]
    t0 = time.perf_counter()
    try:
        r = subprocess.run(cmd, cwd=copy_root, env=env, capture_output=True, text=True, timeout=timeout,
                           start_new_session=True)
    except subprocess.TimeoutExpired:
        return "timeout", time.perf_counter() - t0
    dt = time.perf_counter() - t0
    if r.returncode == 0:
        return "survived", dt
    if r.returncode == 1:
        return "killed", dt
    return "error", dt  # collection/import error (also a kill: the tests refused the mutant)


def run(modules: list[str], timeout: float, verbose: bool, only: set[int] | None = None) -> list[Mutant]:
    results: list[Mutant] = []
    with tempfile.TemporaryDirectory(prefix="mutation-") as d:
        copy_root = Path(d)
        _copy_project(copy_root)
        for module in modules:
            tests = [t for t in MODULES[module] if (copy_root / t.split("::")[0]).is_file()]  # as copied at the start
            if not tests:  # nothing tests this module: every mutant survives
                print(f"{module}: no test files", flush=True)
                results += [m for m, _ in mutants(module) if only is None or m.index in only]
                for m in results:
                    m.outcome = m.outcome or "survived"
                continue
            original = (ROOT / module).read_text()
            baseline, secs = _pytest(copy_root, tests, timeout * 3)
            if baseline != "survived":
                raise SystemExit(f"{module}: its tests {tests} fail without any mutation ({baseline})")
            print(f"{module}: tests {' '.join(tests)} pass unmutated in {secs:.1f} s", flush=True)
            try:
                for m, text in mutants(module):
                    if only is not None and m.index not in only:
                        continue
                    (copy_root / module).write_text(text)
                    m.outcome, m.seconds = _pytest(copy_root, tests, timeout)
                    results.append(m)
                    if verbose or m.outcome == "survived":
                        print(f"  {m.outcome:<8} {module}:{m.line} #{m.index} {m.description} ({m.seconds:.1f} s)",
                              flush=True)
            finally:
                (copy_root / module).write_text(original)
    return results


def summary(results: list[Mutant]) -> list[dict]:
    rows = []
    for module in dict.fromkeys(m.module for m in results):
        ms = [m for m in results if m.module == module]
        killed = sum(m.outcome != "survived" for m in ms)
        rows.append({"module": module, "mutants": len(ms), "killed": killed,
                     "timeouts": sum(m.outcome == "timeout" for m in ms),
                     "kill_rate": killed / len(ms) if ms else None,
                     "survivors": [f"line {m.line} #{m.index}: {m.description}" for m in ms if m.outcome == "survived"]})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--module", action="append", choices=list(MODULES), help="only this module (repeatable)")
    ap.add_argument("--timeout", type=seconds, default=120.0, help="seconds per mutant's test run")
    ap.add_argument("--list", action="store_true", help="list the mutants, run nothing")
    ap.add_argument("--json", type=new_file, help="write every mutant's outcome here")
    ap.add_argument("--only", type=indices, help="comma-separated mutant indices (with one --module; see --list)")
    ap.add_argument("-v", "--verbose", action="store_true")
    args = ap.parse_args()
    modules = args.module or list(MODULES)
    if args.list:
        for module in modules:
            for m, _ in mutants(module):
                print(f"{module}:{m.line} #{m.index} {m.description}")
        return
    only = args.only
    if only is not None:
        if len(modules) != 1:
            ap.error("--only needs exactly one --module")
        unknown = sorted(only - {m.index for m, _ in mutants(modules[0])})
        if unknown:
            ap.error(f"--only: {modules[0]} has no mutant {unknown[0]} (see --list)")
    results = run(modules, args.timeout, args.verbose, only)
    rows = summary(results)
    print(f"\n{'module':<32} {'mutants':>7} {'killed':>7} {'of which timeouts':>17} {'kill rate':>9}")
    for r in rows:
        print(f"{r['module']:<32} {r['mutants']:>7} {r['killed']:>7} {r['timeouts']:>17} {r['kill_rate']:>9.1%}")
    total = sum(r["mutants"] for r in rows)
    killed = sum(r["killed"] for r in rows)
    if total:
        timeouts = sum(r["timeouts"] for r in rows)
        print(f"{'all':<32} {total:>7} {killed:>7} {timeouts:>17} {killed / total:>9.1%}")
    if args.json:
        Path(args.json).write_text(json.dumps({"summary": rows, "mutants": [asdict(m) for m in results]}, indent=2) + "\n")


if __name__ == "__main__":
    main()

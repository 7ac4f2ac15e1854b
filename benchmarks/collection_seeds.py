"""Collection in rounds against one-shot collection of the same budget over several collection
seeds, from nothing: the measurement of docs/results.md's "Four more collection seeds".

    ./run python benchmarks/collection_seeds.py --seeds 2025-2028 [--recipe paper-rounds-committee-kept]
        [--rounds K] [--between-trials 4] [--trials 300] [--training-seeds 2021,...] [--eval-seed S]
        [--workers 2] [--work DIR]

For each collection seed S: `pipe reproduce --recipe R --seed S --one-shot` (the recipe's rounds and
one-shot collection of the same budgets; each round's own evaluation runs --between-trials trials,
which the episodes do not depend on), then each collection's final episodes trained again pooled
(`pipe train --pooled --dmax tested`, the paper's design, which pools both tasks) with each training
seed and evaluated with ours on the same --trials held-out trials per task (`pipe eval --methods
ours`). Last, per task, `pipe compare` of every pair, one-shot first, by collection seed and then
training seed: each pair's table, then the pooled one, whose trusted-and-wrong test is stratified by
pair. The pairs are this call's, then those earlier calls finished in WORK (both evaluations' results
written), so a sweep grown by later calls is compared whole. More than one training seed tells what a
seed's episodes teach from what one training run happened to learn (docs/results.md: collection seed
2030's verdict turns with the training seed).
Every step is a `pipe` command, and each resumes: after a stop, the same call finishes what was
left, and a later call with more seeds or training seeds runs only what they add.

Output under WORK (default out/collection-seeds-<recipe>): seed-S/ (the reproduction), its
final-one-shot-train<T>/ and final-rounds-train<T>/ (mdes/, eval-<task>/), and compare-<task>.txt
and .json (every pair in WORK).
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

from pipeline.atomic import write_bytes
from pipeline.commands.options import seed_of
from pipeline.recipe import load_recipe
from pipeline.rounds import RoundsPlan
from pipeline.runs.schemas import ONE_SHOT, RESULTS_FILE, ROUNDS
from planner.errors import UserError
from arguments import count, seed_list  # benchmarks/ is on the path when a script runs

SIDES = (ONE_SHOT, ROUNDS)  # the order of each pair given to `pipe compare`: A, then B


@dataclass(frozen=True)
class Sweep:
    recipe: str  # as given: a built-in recipe's name or a TOML file
    plan: RoundsPlan  # the recipe's rounds, at its own seed (a seed moves no file)
    seeds: tuple[int, ...]
    between_trials: int
    trials: int
    training_seeds: tuple[int, ...]
    eval_seed: int
    workers: int
    work: Path

    @property
    def tasks(self) -> list[str]:
        return self.plan.tasks

    def home(self, seed: int) -> Path:
        return self.work / f"seed-{seed}"

    def final_data(self, seed: int, side: str) -> Path:
        """The last round's tables: of all rounds' episodes (rounds), or of one shot of the whole budget."""
        plan = replace(self.plan, out=self.home(seed))
        last = plan.rounds - 1
        return (plan.layout(last) if side == ROUNDS else plan.one_shot_layout(last)).data

    def final(self, seed: int, side: str, training_seed: int) -> Path:
        """One collection's final MDEs and their evaluations, trained with one training seed."""
        return self.home(seed) / f"final-{side}-train{training_seed}"

    def final_eval(self, seed: int, side: str, training_seed: int, task: str) -> Path:
        return self.final(seed, side, training_seed) / f"eval-{task}"


def seed_commands(sweep: Sweep, seed: int) -> list[list[str]]:
    """The `pipe` commands (their arguments) that collect, train and evaluate one collection seed."""
    home = sweep.home(seed)
    commands = [["reproduce", "--recipe", sweep.recipe, "--seed", str(seed), "--rounds", str(sweep.plan.rounds),
                 "--one-shot", "--trials", str(sweep.between_trials), "--workers", str(sweep.workers),
                 "--out", str(home), "--quiet"]]
    for training_seed in sweep.training_seeds:
        for side in SIDES:
            mdes = sweep.final(seed, side, training_seed) / "mdes"
            commands.append(["train", str(sweep.final_data(seed, side)), "--out", str(mdes), "--recipe",
                             sweep.recipe, "--pooled", "--dmax", "tested", "--seed", str(training_seed), "--quiet"])
            commands += [["eval", "--task", task, "--mdes", str(mdes), "--recipe", sweep.recipe, "--methods", "ours",
                          "--seed", str(sweep.eval_seed), "--trials", str(sweep.trials), "--workers",
                          str(sweep.workers), "--out", str(sweep.final_eval(seed, side, training_seed, task)),
                          "--quiet"] for task in sweep.tasks]
    return commands


def finished_pairs(sweep: Sweep, task: str) -> list[tuple[int, int]]:
    """(collection seed, training seed) of each pair in WORK whose two evaluations of `task` finished
    (results.json is written after an evaluation's last trial), by seed and then training seed."""
    found = set()
    for final in sweep.work.glob(f"seed-*/final-{ONE_SHOT}-train*"):
        named = re.fullmatch(rf"seed-(\d+)/final-{ONE_SHOT}-train(\d+)", final.relative_to(sweep.work).as_posix())
        if named is None:
            continue
        seed, training_seed = int(named[1]), int(named[2])
        if all((sweep.final_eval(seed, side, training_seed, task) / RESULTS_FILE).is_file() for side in SIDES):
            found.add((seed, training_seed))
    return sorted(found)


def compare_command(sweep: Sweep, task: str) -> list[str]:
    """`pipe compare` of each collection seed's and training seed's one-shot and rounds evaluation of
    `task`: this call's pairs by collection seed and then training seed, then the pairs earlier calls
    finished in WORK."""
    pairs = [(s, t) for s in sweep.seeds for t in sweep.training_seeds]
    pairs += [p for p in finished_pairs(sweep, task) if p not in pairs]
    return ["compare", *(str(sweep.final_eval(s, side, t, task)) for s, t in pairs for side in SIDES)]


def _run(args: list[str], capture: bool = False) -> str:
    """One step (its output passed through, or returned when `capture`); a failed step ends the sweep
    with its exit code, after its own one-line error."""
    if not capture:
        print(f"$ pipe {' '.join(args)}", flush=True)
    done = subprocess.run([sys.executable, "-c", "from pipeline.cli import main; main()", *args],
                          stdout=subprocess.PIPE if capture else None, text=True)
    if done.returncode != 0:
        print(f"pipe {args[0]} exited with {done.returncode}; rerun this script to resume", file=sys.stderr)
        sys.exit(done.returncode)
    return done.stdout or ""


def _sweep(ap: argparse.ArgumentParser, args: argparse.Namespace) -> Sweep:
    """The sweep the arguments ask for, checked against the recipe before any step runs."""
    try:
        recipe = load_recipe(args.recipe)
        rounds = args.rounds or recipe.rounds.rounds
        if rounds < 2:
            raise UserError(f"recipe {recipe.name} collects in one round; give --rounds K (K >= 2)")
        work = args.work or Path("out") / f"collection-seeds-{recipe.name}"
        plan = RoundsPlan(recipe, work, rounds)  # refuses a budget that does not split into the rounds
    except UserError as e:
        ap.error(str(e))
    return Sweep(args.recipe, plan, args.seeds, args.between_trials, args.trials,
                 args.training_seeds or (seed_of(None, recipe),), seed_of(args.eval_seed, recipe), args.workers, work)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=seed_list, required=True,
                    help="collection seeds: a comma-separated list of seeds or ranges, e.g. 2025-2028,2031")
    ap.add_argument("--recipe", default="paper-rounds-committee-kept", help="a recipe that collects in rounds")
    ap.add_argument("--rounds", type=count(2), help="rounds per collection (default: the recipe's)")
    ap.add_argument("--between-trials", type=count(1), default=4, help="trials of each round's own evaluation")
    ap.add_argument("--trials", type=count(1), default=300, help="held-out trials per task of the final evaluations")
    ap.add_argument("--training-seeds", type=seed_list,
                    help="seeds of the final trainings, e.g. 2021-2023: each trains both collections again "
                    "and is a pair of its own in the comparison (default: the recipe's seed)")
    ap.add_argument("--eval-seed", type=count(0), help="base seed of the held-out trials (default: the recipe's)")
    ap.add_argument("--workers", type=count(1), default=2, help="episodes and trials run at once")
    ap.add_argument("--work", type=Path, help="output folder (default: out/collection-seeds-<recipe name>)")
    sweep = _sweep(ap, ap.parse_args())
    for seed in sweep.seeds:
        start = time.perf_counter()
        for args in seed_commands(sweep, seed):
            _run(args)
        print(f"collection seed {seed}: {time.perf_counter() - start:.0f} s", flush=True)
    for task in sweep.tasks:
        args = compare_command(sweep, task)
        text = _run(args, capture=True)
        print(text, end="", flush=True)
        write_bytes(sweep.work / f"compare-{task}.txt", text.encode())
        write_bytes(sweep.work / f"compare-{task}.json", _run([*args, "--json"], capture=True).encode())


if __name__ == "__main__":
    main()

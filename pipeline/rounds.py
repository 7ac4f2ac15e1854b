"""`pipe reproduce --rounds K`: collection in rounds, each round planned with the MDEs of the one before.

Round 0 collects as one-shot collection does (the recipe's planning modes in rotation). Round k >= 1
collects its share of the budget by planning with `ours` and round k-1's MDEs, in rotation with any
baselines the recipe keeps (`rounds.methods`, per task); every other episode of ours explores: it
plans with each precondition's dmax widened by the recipe's `explore_band`
(planner.mde.MDESet.widened), so its plan may take transitions just past the boundary, where the MDE
is least sure, and executing them labels that region for every model; with `explore = "boundary"`
a model is trusted only within the band around dmax (MDESet.near_boundary), so the fast queues can
only plan through those transitions; with `explore = "disagreement"` a model is trusted only where
the round's committee (its MDEs and `committee - 1` more trained on the same episodes with the next
training seeds, OUT/ROUND_k/committee/) disagrees on the precondition (planner.mde.Committee).
Episodes are numbered across rounds and seeded by their
number, so round k's episode n starts where one-shot collection's episode n does. After each round
the MDEs are retrained on every round's episodes, earlier episodes keeping their splits
(pipeline.augment.splits.extend_split), and `ours` is evaluated on the recipe's held-out seeds.

    OUT/ROUND_k/runs/<task>/   that round's episodes (the usual run format; the manifest records the
                               round, the MDEs that planned each episode, its band or committee)
    OUT/ROUND_k/data|mdes|eval the tables, MDEs and evaluation after round k
    OUT/ROUND_k/committee/seed_<s>/  with a committee: the other members, for round k+1's exploration
    OUT/ROUND_k/round.json     written last: a finished round, skipped on resume
    OUT/ONE_SHOT/              with `one_shot`: the same budgets collected in one shot, for comparison
                               (ONE_SHOT/size_k/round.json: its budget k finished, skipped on resume)
    OUT/rounds.json, OUT/rounds.png, OUT/report.md (with the labels each round's episodes gave,
                               pipeline.round_labels)
"""

from __future__ import annotations

from pathlib import Path

from pipeline import atomic
from pipeline.augment.splits import episode_splits
from pipeline.collect.runner import CollectRequest, collect
from pipeline.curve import episode_index, plot_curve, point_rows
from pipeline.evaluate.compare import compare_trials, trusted_and_wrong_text
from pipeline.recipe import Recipe
from pipeline.reporting import SILENT, Reporter
from pipeline.reproduce import (
    ReproduceLayout, augment_stage, claim_output, eval_stage, recipe_tasks, train_stage,
)
from pipeline.round_labels import labels_table, round_labels
from pipeline.runs.schemas import ONE_SHOT, ROUNDS, RoundInfo, validate
from pipeline.runs.trials import read_trials
from pipeline.sole_writer import sole_writer
from pipeline.train.trainer import METRICS_FILE, train_all
from planner.errors import UserError
from planner.methods import LEARNED
from planner.schema import AtLeastOne, read_json_file, request

ROUND_FILE = "round.json"
ROUNDS_FILE = "rounds.json"


def read_round(path: Path, round: int, episodes: dict[str, int], collection: str = ROUNDS) -> dict:
    """A finished round's round.json (or one-shot collection's at that round's budget), checked against
    its schema and against the round, episode budget and collection this run expects of it (one line
    on damage, or a file of another run's round)."""
    fix = f"delete {path} to run that round again"
    info = read_json_file(path, UserError, fix)
    validate(RoundInfo, info, path, fix)
    held = next((r["collection"] for r in info["rows"]), collection)  # the schema allows one collection a file
    if info["round"] != round or info["episodes"] != episodes or held != collection:
        raise UserError(f"{path} holds {_round_text(info['round'], info['episodes'], held)}, not "
                        f"{_round_text(round, episodes, collection)}: another recipe's rounds; choose another "
                        f"--out, or {fix}")
    return info


def _round_text(round: int, episodes: dict[str, int], collection: str) -> str:
    return f"round {round} on {episodes} episodes" + ("" if collection == ROUNDS else f" of {collection} collection")


def round_sizes(total: int, rounds: int) -> list[int]:
    """A task's episode budget in `rounds` parts, as equal as possible, the earlier rounds larger."""
    if rounds < 1 or total < rounds:
        raise UserError(f"cannot split {total} episodes into {rounds} rounds; give at most {total} rounds")
    base, extra = divmod(total, rounds)
    return [base + (1 if k < extra else 0) for k in range(rounds)]


@request
class RoundsPlan:
    recipe: Recipe
    out: Path
    rounds: AtLeastOne

    def __post_init__(self) -> None:
        for t in recipe_tasks(self.recipe):
            round_sizes(self.recipe.collect.episodes[t], self.rounds)

    @property
    def tasks(self) -> list[str]:
        return recipe_tasks(self.recipe)

    def sizes(self, task: str) -> list[int]:
        return round_sizes(self.recipe.collect.episodes[task], self.rounds)

    def first(self, task: str, k: int) -> int:
        return sum(self.sizes(task)[:k])

    def budget(self, k: int) -> dict[str, int]:
        """Episodes per task after round k."""
        return {t: self.first(t, k + 1) for t in self.tasks}

    def layout(self, k: int) -> ReproduceLayout:
        return ReproduceLayout(self.out / f"ROUND_{k}")

    @property
    def committee_seeds(self) -> list[int]:
        """Training seeds of the committee members beside each round's MDEs (seed + 1, ...)."""
        return [self.recipe.seed + i for i in range(1, self.recipe.rounds.committee)]

    def committee(self, k: int) -> list[Path]:
        """The MDE sets beside round k's MDEs in its committee, by training seed (none without one)."""
        return [self.layout(k).root / "committee" / f"seed_{s}" for s in self.committee_seeds]

    @property
    def one_shot_root(self) -> Path:
        return self.out / "ONE_SHOT"

    def one_shot_layout(self, k: int) -> ReproduceLayout:
        """One-shot collection's tables, MDEs and evaluation at round k's budget."""
        return ReproduceLayout(self.one_shot_root / f"size_{k}")


def _train_committee(plan: RoundsPlan, k: int, say) -> None:
    """Round k's other committee members: its MDEs' training on the same tables, with the next seeds.
    Trained when round k+1 needs them (the last round's would plan nothing); a member whose
    metrics.json (written last) exists is finished and kept, so a killed run resumes here."""
    for member, (seed, out) in enumerate(zip(plan.committee_seeds, plan.committee(k)), start=2):
        if (out / METRICS_FILE).is_file():
            continue
        say(f"round {k}: train committee member {member} of {plan.recipe.rounds.committee} (seed {seed})")
        train_all(plan.layout(k).data, out, seed=seed, config=plan.recipe.train_config(), plots=False)


def _collect_round(plan: RoundsPlan, k: int, mdes: Path | None, workers: int, progress: Reporter, say) -> None:
    lay = plan.layout(k)
    for t in plan.tasks:
        n = plan.sizes(t)[k]
        rotation = None if mdes is None else plan.recipe.rounds.methods_for(t)  # round 0: the recipe's
        say(f"round {k}: collect {t}: {n} episodes" + (
            "" if rotation is None else f", planned by {', '.join(rotation)} in rotation"))
        collect(CollectRequest(
            run_dir=lay.run(t), task=t, episodes=n, seed=plan.recipe.seed, workers=workers,
            config=plan.recipe.collect, recipe_name=plan.recipe.name, mdes_dir=mdes,
            first_index=plan.first(t, k), rotation=rotation,
            explore_band=0.0 if mdes is None else plan.recipe.rounds.explore_band,
            explore=plan.recipe.rounds.explore, committee=() if mdes is None else tuple(plan.committee(k - 1)),
            round=k,
            sim_workers=plan.recipe.collect.sim_workers,
        ), progress=progress)


def _learn_and_eval(plan: RoundsPlan, root: Path, runs: list[Path], pinned: dict[str, str] | None, keep,
                    workers: int, progress: Reporter, say) -> tuple[dict, dict]:
    """Tables, MDEs and ours' evaluation under `root`; returns (dataset.json, results)."""
    lay = ReproduceLayout(root)
    dataset = augment_stage(plan.recipe, runs, lay.data, keep=keep, pinned=pinned)
    train_stage(plan.recipe, lay.data, lay.mdes)
    results = eval_stage(plan.recipe, lay.mdes, lay.eval, methods=(LEARNED,), workers=workers,
                         progress=progress, say=say)
    return dataset, results


def reproduce_rounds(recipe: Recipe, out: Path, rounds: int, *, one_shot: bool = False, workers: int = 1,
                     progress: Reporter = SILENT, say=lambda msg: None) -> dict:
    plan = RoundsPlan(recipe, Path(out), rounds)
    with sole_writer(plan.out):  # one reproduction per output directory; each stage holds its own too
        claim_output(plan.out, recipe, rounds)
        return _reproduce_rounds(plan, one_shot, workers, progress, say)


def _reproduce_rounds(plan: RoundsPlan, one_shot: bool, workers: int, progress: Reporter, say) -> dict:
    recipe, rounds = plan.recipe, plan.rounds
    rows: list[dict] = []
    mdes: Path | None = None
    pinned: dict[str, str] | None = None
    for k in range(rounds):
        lay = plan.layout(k)
        done = lay.root / ROUND_FILE
        if done.is_file():  # a finished round: resume after it, never redo it
            finished = read_round(done, k, plan.budget(k))
            say(f"round {k}: done earlier")
        else:
            if k > 0:
                _train_committee(plan, k - 1, say)
            _collect_round(plan, k, mdes, workers, progress, say)
            runs = [plan.layout(j).run(t) for j in range(k + 1) for t in plan.tasks]
            say(f"round {k}: train on {plan.budget(k)} episodes, evaluate {LEARNED}")
            dataset, results = _learn_and_eval(plan, lay.root, runs, pinned, None, workers, progress, say)
            finished = _record_round(done, k, plan.budget(k), dataset, results, ROUNDS)
        pinned = episode_splits(finished["splits"])
        rows += finished["rows"]
        mdes = lay.mdes
    paired: list[dict] = []
    if one_shot:
        rows += _one_shot(plan, workers, progress, say)
        paired = _paired_with_one_shot(plan)
    summary = {"recipe": recipe.name, "seed": recipe.seed, "rounds": rounds,
               "explore_band": recipe.rounds.explore_band, "explore": recipe.rounds.explore,
               "committee": recipe.rounds.committee,
               "methods": {t: list(recipe.rounds.methods_for(t)) for t in plan.tasks},
               "per_task_mdes": recipe.train.per_task, "points": rows, "paired": paired,
               "labels": _labels(plan, one_shot)}
    atomic.write_json(plan.out / ROUNDS_FILE, summary)
    plot_curve(rows, plan.out / "rounds.png", series="collection", trusted_and_wrong=True)
    atomic.write_bytes(plan.out / "report.md", rounds_report(summary).encode())
    return summary


def _record_round(path: Path, k: int, budget: dict[str, int], dataset: dict, results: dict, collection: str) -> dict:
    """Write a finished round's round.json (last, so that a rerun skips the round) and return it."""
    finished = {"round": k, "episodes": budget, "splits": dataset["splits"],
                "rows": point_rows(results, budget, collection=collection, round=k)}
    atomic.write_json(path, finished)
    return finished


def _one_shot(plan: RoundsPlan, workers: int, progress: Reporter, say) -> list[dict]:
    """The same budgets collected in one shot: round 0's episodes, then the recipe's rotation for the
    rest (episodes of the same numbers and seeds); MDEs on each budget's prefix, ours evaluated. Each
    budget's round.json is written last, so a rerun skips the budgets already finished."""
    root = plan.one_shot_root
    first = read_round(plan.layout(0).root / ROUND_FILE, 0, plan.budget(0))
    rows = [dict(r, collection=ONE_SHOT) for r in first["rows"]]
    done = {k: plan.one_shot_layout(k).root / ROUND_FILE for k in range(1, plan.rounds)}
    rest = {t: sum(plan.sizes(t)) - plan.sizes(t)[0] for t in plan.tasks}
    runs = [plan.layout(0).run(t) for t in plan.tasks] + [root / "runs" / t for t in plan.tasks if rest[t]]
    if all(path.is_file() for path in done.values()):
        say("one-shot: done earlier")
    else:
        for t in plan.tasks:
            if rest[t]:
                say(f"one-shot: collect {t}: episodes {plan.sizes(t)[0]} to {sum(plan.sizes(t)) - 1}")
                collect(CollectRequest(
                    run_dir=root / "runs" / t, task=t, episodes=rest[t], seed=plan.recipe.seed, workers=workers,
                    config=plan.recipe.collect, recipe_name=plan.recipe.name, first_index=plan.sizes(t)[0],
                    sim_workers=plan.recipe.collect.sim_workers,
                ), progress=progress)
    for k, path in done.items():
        budget = plan.budget(k)
        if path.is_file():
            finished = read_round(path, k, budget, collection=ONE_SHOT)
        else:
            say(f"one-shot: train on {budget} episodes, evaluate {LEARNED}")
            dataset, results = _learn_and_eval(plan, plan.one_shot_layout(k).root, runs, None,
                                               lambda e, b=budget: episode_index(e) < b[e.task], workers,
                                               progress, say)
            finished = _record_round(path, k, budget, dataset, results, ONE_SHOT)
        rows += finished["rows"]
    return rows


def _labels(plan: RoundsPlan, one_shot: bool) -> list[dict]:
    """Each round's labels, from the last round's dataset (every round's episodes); one-shot's from
    its full budget's dataset, counted by the same episode numbers (round 0's are the same episodes)."""
    firsts = {t: [plan.first(t, k) for k in range(plan.rounds + 1)] for t in plan.tasks}
    last = plan.rounds - 1
    labels = round_labels(plan.layout(last).data, firsts, ROUNDS)
    if one_shot and last > 0:
        labels += round_labels(plan.one_shot_layout(last).data, firsts, ONE_SHOT)
    return labels


def _paired_with_one_shot(plan: RoundsPlan) -> list[dict]:
    """ours after each round k >= 1 against one-shot collection of the same budget, trial by trial on
    the same held-out seeds (pipeline.evaluate.compare; A is one-shot, B rounds)."""
    return [dict(row, round=k) for k in range(1, plan.rounds)
            for row in compare_trials(read_trials(plan.one_shot_layout(k).eval),
                                      read_trials(plan.layout(k).eval))]


def rounds_report(summary: dict) -> str:
    lines = [f"# Collection in rounds: recipe {summary['recipe']}, {summary['rounds']} rounds, "
             + (f"exploration by the disagreement of a committee of {summary['committee']} MDE sets"
                if summary.get("committee", 1) > 1 else
                f"exploration band {summary['explore_band']:g} ({summary['explore']})"), "",
             "Later rounds planned by " + "; ".join(f"{t}: {', '.join(m)}" for t, m in summary["methods"].items())
             + " (in rotation). MDEs: " + ("one per task, skill and model" if summary.get("per_task_mdes")
                                             else "one per skill and model, pooled over the tasks (the paper's)")
             + ".", "",
             "ours after each round, trained on every round's episodes so far, on the recipe's held-out "
             "seeds; one-shot rows (if any) train on the same number of episodes collected at once.", "",
             "| collection | round | training episodes | task | success | 95 % CI | trusted and wrong | "
             "median plan s |", "|---|---|---|---|---|---|---|---|"]
    for r in sorted(summary["points"], key=lambda r: (r["task"], r["collection"], r["total_episodes"])):
        lo, hi = r["success_ci95"]
        tw = "-" if r["trusted_and_wrong_rate"] is None else f"{r['trusted_and_wrong_rate']:.3f}"
        lines.append(f"| {r['collection']} | {r.get('round', '-')} | {r['total_episodes']} | {r['task']} | "
                     f"{r['successes']}/{r['trials']} | [{lo:.2f}, {hi:.2f}] | {tw} | "
                     f"{r['planning_time_s_median']:.3f} |")
    if summary.get("paired"):
        lines += ["", "## Rounds against one-shot collection, trial by trial", "",
                  "The same held-out trials planned with each collection's MDEs at the same budget. p: two-sided "
                  "exact tests (success: McNemar on the trials only one collection reached the goal on; trusted "
                  "and wrong: Fisher on those steps and the rest). In brackets: wrong steps another model got right.",
                  "", "| round | task | trials | success one-shot | success rounds | p | trusted and wrong one-shot | "
                  "trusted and wrong rounds | p |", "|---|---|---|---|---|---|---|---|---|"]
        for r in summary["paired"]:
            s1, s2 = r["successes"]
            lines.append(f"| {r['round']} | {r['task']} | {r['trials']} | {s1} | {s2} | {r['success_p']:.2g} | "
                         f"{trusted_and_wrong_text(r, 0)} | {trusted_and_wrong_text(r, 1)} | "
                         f"{r['trusted_and_wrong_p']:.2g} |")
    if summary.get("labels"):
        lines += ["", "## Labels the episodes of each round gave", "",
                  "Per task, skill and model: transitions of that round's episodes whose prediction was wrong, of "
                  "all its transitions (each labels every model). One-shot's columns count its episodes of the same "
                  "numbers. A later round with no wrong label where earlier ones had some went only where the model "
                  "is right: MDEs retrained on it learn the failure region from the earlier rounds' labels alone.",
                  "", *labels_table(summary["labels"])]
    lines += ["", "Plot: `rounds.png`.", ""]
    return "\n".join(lines)

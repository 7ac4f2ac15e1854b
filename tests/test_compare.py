"""`pipe compare`: the exact tests against textbook values, the pairing of two evaluations by seed,
and the door (missing or damaged evaluation directories, nothing shared) as one line and exit 2."""

from __future__ import annotations

import itertools
import json
import math
from fractions import Fraction

import pytest
from cli_helpers import assert_one_line, run_cli

from pipeline.evaluate.compare import (binomial_two_sided, compare_trials, fisher_two_sided, pool_comparisons,
                                      stratified_two_sided)
from pipeline.runs.trials import TRIALS

BOX = "rod-in-box"
SIM, PP = "simulator", "analytical-pick-place"


@pytest.mark.parametrize(("k", "n", "p"), [
    (0, 5, 2 / 32),  # all five discordant pairs one way: 2 * (1/2)^5
    (5, 5, 2 / 32),
    (2, 10, 2 * (1 + 10 + 45) / 1024),
    (1, 2, 1.0),  # the smaller tail is more than half: capped at 1
    (0, 0, 1.0),  # no discordant pair: no evidence
    (0, 1, 1.0),
])
def test_mcnemar_exact_by_hand(k, n, p):
    assert binomial_two_sided(k, n) == pytest.approx(p, abs=1e-12)


@pytest.mark.parametrize(("table", "p"), [
    # Fisher's tea-tasting table: two-sided p = (1 + 16 + 16 + 1) / 70
    ((3, 1, 1, 3), 34 / 70),
    # the textbook 2 x 2 example of Fisher's exact test (e.g. Wikipedia, "Fisher's exact test"): 0.002759
    ((1, 9, 11, 3), 0.0027594),
    ((0, 10, 0, 10), 1.0),  # no wrong step on either side
    ((5, 0, 0, 5), 2 / math.comb(10, 5)),  # the two most extreme tables of ten
])
def test_fisher_exact_by_hand(table, p):
    got = fisher_two_sided(*table)
    assert got == pytest.approx(p, abs=1e-6)
    a, b, c, d = table
    assert fisher_two_sided(c, d, a, b) == pytest.approx(got, abs=1e-12)  # which side is A does not matter
    assert fisher_two_sided(a, c, b, d) == pytest.approx(got, abs=1e-12)  # nor which margin is the row



def _exact_fisher(a: int, b: int, c: int, d: int) -> Fraction:
    """The definition in exact rationals: the tables of these margins no more likely than (a, b, c, d)."""
    row, col, n = a + b, a + c, a + b + c + d
    prob = [Fraction(math.comb(row, x) * math.comb(n - row, col - x), math.comb(n, col))
            for x in range(max(0, col - (c + d)), min(row, col) + 1)]
    observed = Fraction(math.comb(row, a) * math.comb(n - row, col - a), math.comb(n, col))
    return min(Fraction(1), sum(p for p in prob if p <= observed))


def test_exact_tests_match_their_definitions_on_every_small_table():
    for n in range(0, 13):
        for k in range(n + 1):
            tail = Fraction(sum(math.comb(n, i) for i in range(min(k, n - k) + 1)), 2 ** n)
            assert binomial_two_sided(k, n) == pytest.approx(float(min(1, 2 * tail)), abs=1e-12)
    for a, b, c, d in itertools.product(range(6), repeat=4):
        got = fisher_two_sided(a, b, c, d)
        assert got == pytest.approx(float(_exact_fisher(a, b, c, d)), abs=1e-12), (a, b, c, d)
        assert 0 < got <= 1, (a, b, c, d)  # a sum of every table can round above 1: a p-value cannot

def _exact_stratified(tables: list[tuple[int, int, int, int]]) -> Fraction:
    """The definition in exact rationals: every combination of tables with these margins, each
    table's top-left cell hypergeometric and independent; the sums no more likely than the observed."""
    laws = []
    for a, b, c, d in tables:
        row, col, n = a + b, a + c, a + b + c + d
        laws.append({x: Fraction(math.comb(row, x) * math.comb(n - row, col - x), math.comb(n, col))
                     for x in range(max(0, col - (c + d)), min(row, col) + 1)})
    law: dict[int, Fraction] = {}
    for xs in itertools.product(*(sorted(w) for w in laws)):
        p = math.prod((w[x] for w, x in zip(laws, xs)), start=Fraction(1))
        law[sum(xs)] = law.get(sum(xs), Fraction(0)) + p
    observed = law[sum(t[0] for t in tables)]
    return min(Fraction(1), sum(p for p in law.values() if p <= observed))


def test_the_stratified_test_matches_its_definition_and_is_fisher_for_one_table():
    cells = range(3)
    for first in itertools.product(cells, repeat=4):
        for second in itertools.product(cells, repeat=4):
            got = stratified_two_sided([first, second])
            assert got == pytest.approx(float(_exact_stratified([first, second])), abs=1e-12), (first, second)
            assert 0 < got <= 1
            assert got == pytest.approx(stratified_two_sided([second, first]), abs=1e-12)  # order of the pairs
        assert stratified_two_sided([first]) == pytest.approx(float(_exact_fisher(*first)), abs=1e-12)
        # a stratum in which nothing went wrong adds no evidence either way
        assert stratified_two_sided([first, (0, 7, 0, 9)]) == pytest.approx(stratified_two_sided([first]), abs=1e-12)
    three = [(2, 5, 0, 7), (1, 3, 2, 2), (0, 4, 1, 1)]
    assert stratified_two_sided(three) == pytest.approx(float(_exact_stratified(three)), abs=1e-12)


def test_stratifying_keeps_a_difference_between_strata_from_passing_for_one_between_the_sides():
    # in each stratum A and B have the same rate (1 in 10, then 5 in 10): no difference between them;
    # pooled, A's 10 steps of the first stratum against B's 90 make A look safer than B
    tables = [(1, 9, 9, 81), (5, 5, 1, 1)]
    pooled = fisher_two_sided(6, 14, 10, 82)
    assert pooled < 0.05
    assert stratified_two_sided(tables) == pytest.approx(1.0)


def step(model: str, wrong: dict[str, bool]) -> dict:
    return {"skill": "pick", "model": model, "terminated": False,
            "models": {m: {"wrong": w, "deviation": 0.1 if w else 0.0, "contact_mismatches": 0} for m, w in wrong.items()}}


def trial(seed: int, goal: bool, t: float, executed: list[dict], method: str = "ours") -> dict:
    return {"task": BOX, "method": method, "seed": seed, "trial": seed // 10, "plan_found": True,
            "goal_reached": goal, "planning_time_s": t, "model_evals": {}, "plan": [], "executed": executed}


def test_two_evaluations_pair_by_seed_by_hand():
    right = step(PP, {SIM: False, PP: False})
    a = [trial(10, True, 1.0, [right]), trial(20, False, 2.0, [step(PP, {SIM: False, PP: True})]),
         trial(30, False, 3.0, [step(SIM, {SIM: True, PP: True})]), trial(40, True, 4.0, [right]),
         trial(90, True, 9.0, [right])]  # only A ran trial 9: left out
    b = [trial(10, False, 0.5, [step(PP, {SIM: True, PP: True})]), trial(20, True, 0.1, [right]),
         trial(30, True, 0.2, [right]), trial(40, True, 0.3, [right]),
         trial(10, True, 0.1, [], method="simulator-only")]  # A did not run this method: no row
    [row] = compare_trials(a, b)
    assert (row["task"], row["method"], row["trials"]) == (BOX, "ours", 4)
    assert row["unshared"] == [1, 0]  # trial 9, said in the note below the table
    assert row["successes"] == [2, 3]
    assert (row["only_a_succeeded"], row["only_b_succeeded"]) == (1, 2)
    assert row["failed_only_in_a"] == [2, 3] and row["failed_only_in_b"] == [1]  # trial numbers
    assert row["success_p"] == pytest.approx(1.0)  # 1 against 2 discordant pairs
    assert row["executed_steps"] == [4, 4] and row["trusted_and_wrong"] == [2, 1]
    assert row["trusted_and_wrong_avoidable"] == [1, 0]  # trial 2's wrong Pick: the simulator was right
    assert row["trusted_and_wrong_p"] == pytest.approx(fisher_two_sided(2, 2, 1, 3))
    assert row["planning_time_s_median"] == [2.5, 0.25]
    assert compare_trials(a, []) == [] and compare_trials([], b) == []



def test_a_clear_difference_gives_small_p_values():
    # A reached the goal in 2 of 10 trials and trusted a wrong Pick in each; B in all 10, never wrong
    wrong, right = step(PP, {SIM: False, PP: True}), step(PP, {SIM: False, PP: False})
    a = [trial(s, s < 2, 1.0, [wrong]) for s in range(10)]
    b = [trial(s, True, 1.0, [right]) for s in range(10)]
    [row] = compare_trials(a, b)
    assert (row["only_a_succeeded"], row["only_b_succeeded"]) == (0, 8)
    assert row["success_p"] == pytest.approx(2 / 2 ** 8)
    assert row["trusted_and_wrong"] == [10, 0] and row["executed_steps"] == [10, 10]
    assert row["trusted_and_wrong_p"] == pytest.approx(2 / math.comb(20, 10))

def test_pairs_pool_by_hand():
    right, wrong = step(PP, {SIM: False, PP: False}), step(PP, {SIM: False, PP: True})
    # pair 1: A fails trial 1 with a wrong step; pair 2 (the same seeds): B fails trials 1 and 2
    a1 = [trial(s, s != 10, 1.0, [wrong if s == 10 else right]) for s in (0, 10, 20)]
    b1 = [trial(s, True, 3.0, [right]) for s in (0, 10, 20)]
    a2 = [trial(s, True, 2.0, [right]) for s in (0, 10, 20)] + [trial(0, True, 1.0, [], method="simulator-only")]
    b2 = [trial(s, s == 0, 4.0, [right if s == 0 else wrong]) for s in (0, 10, 20, 30)]  # trial 3: B alone
    [row] = pool_comparisons([(a1, b1), (a2, b2)])  # simulator-only: B of pair 2 did not run it
    assert (row["task"], row["method"], row["pairs"], row["trials"]) == (BOX, "ours", 2, 6)
    assert row["successes"] == [5, 4] and (row["only_a_succeeded"], row["only_b_succeeded"]) == (2, 1)
    assert row["success_p"] == pytest.approx(binomial_two_sided(2, 3))
    assert row["executed_steps"] == [6, 6] and row["trusted_and_wrong"] == [1, 2]
    assert row["trusted_and_wrong_avoidable"] == [1, 2]  # the simulator was right each time
    assert row["trusted_and_wrong_p"] == pytest.approx(stratified_two_sided([(1, 2, 0, 3), (0, 3, 2, 1)]))
    assert row["planning_time_s_median"] == [1.5, 3.5]
    assert pool_comparisons([(a1, b1)]) == [
        {**{k: v for k, v in compare_trials(a1, b1)[0].items()
            if k not in ("unshared", "failed_only_in_a", "failed_only_in_b")}, "pairs": 1}]


def write_eval(path, trials: list[dict]) -> None:
    path.mkdir(parents=True)
    (path / TRIALS).write_text("".join(json.dumps(t) + "\n" for t in trials))


def test_pipe_compare_prints_the_pairs(tmp_path, monkeypatch, capsys):
    right, wrong = step(PP, {SIM: False, PP: False}), step(PP, {SIM: True, PP: True})
    write_eval(tmp_path / "A", [trial(s, s != 30, 1.0, [wrong if s == 30 else right]) for s in (10, 20, 30)])
    write_eval(tmp_path / "B", [trial(s, True, 0.5, [right]) for s in (10, 20, 30)])
    code, out = run_cli(monkeypatch, capsys, "compare", str(tmp_path / "A"), str(tmp_path / "B"), "--json")
    assert code == 0, out
    [row] = json.loads(out)["rows"]
    assert row["successes"] == [2, 3] and row["failed_only_in_a"] == [3] and row["trusted_and_wrong"] == [1, 0]
    code, out = run_cli(monkeypatch, capsys, "compare", str(tmp_path / "A"), str(tmp_path / "B"))
    assert code == 0 and "2/3" in out and "3/3" in out and "only A failed trials 3" in out
    assert "left out" not in out  # both ran every trial
    (tmp_path / "B" / TRIALS).write_text((tmp_path / "B" / TRIALS).read_text().rstrip("\n")[:-5])  # a cut last line
    code, out = run_cli(monkeypatch, capsys, "compare", str(tmp_path / "A"), str(tmp_path / "B"))
    assert code == 0 and "compared on the 2 trials both ran; left out 1 of A's and 0 of B's" in " ".join(out.split())
    assert "same evaluation" not in out and "not compared" not in out


def test_pipe_compare_says_what_only_one_side_ran_and_a_directory_compared_with_itself(tmp_path, monkeypatch, capsys):
    right = step(PP, {SIM: False, PP: False})
    write_eval(tmp_path / "A", [trial(s, True, 1.0, [right]) for s in (10, 20)]
               + [trial(10, True, 1.0, [right], method="simulator-only")])
    write_eval(tmp_path / "B", [trial(s, True, 1.0, [right]) for s in (10, 20)])
    code, out = run_cli(monkeypatch, capsys, "compare", str(tmp_path / "A"), str(tmp_path / "B"))
    assert code == 0 and "only A ran rod-in-box simulator-only: not compared" in " ".join(out.split())
    code, out = run_cli(monkeypatch, capsys, "compare", str(tmp_path / "A"), str(tmp_path / "B"), "--json")
    assert json.loads(out)["only_in_a"] == [[BOX, "simulator-only"]] and json.loads(out)["only_in_b"] == []
    code, out = run_cli(monkeypatch, capsys, "compare", str(tmp_path / "A"), str(tmp_path / "A"))
    assert code == 0 and "A and B are the same evaluation directory" in " ".join(out.split())


def test_pipe_compare_of_two_pairs_prints_each_and_the_pool(tmp_path, monkeypatch, capsys):
    right, wrong = step(PP, {SIM: False, PP: False}), step(PP, {SIM: True, PP: True})
    write_eval(tmp_path / "A1", [trial(s, s != 30, 1.0, [wrong if s == 30 else right]) for s in (10, 20, 30)])
    write_eval(tmp_path / "B1", [trial(s, True, 0.5, [right]) for s in (10, 20, 30)])
    write_eval(tmp_path / "A2", [trial(s, True, 1.0, [right]) for s in (10, 20)]
               + [trial(10, True, 1.0, [right], method="simulator-only")])
    write_eval(tmp_path / "B2", [trial(s, s != 20, 0.5, [wrong if s == 20 else right]) for s in (10, 20)]
               + [trial(10, True, 1.0, [right], method="simulator-only")])
    dirs = [str(tmp_path / d) for d in ("A1", "B1", "A2", "B2")]
    code, out = run_cli(monkeypatch, capsys, "compare", *dirs, "--json")
    assert code == 0, out
    got = json.loads(out)
    assert [(p["a"], p["b"]) for p in got["pairs"]] == [(dirs[0], dirs[1]), (dirs[2], dirs[3])]
    assert [r["successes"] for r in got["pairs"][0]["rows"]] == [[2, 3]]
    ours, sim = got["pooled"]
    assert (ours["method"], ours["pairs"], ours["trials"], ours["successes"]) == ("ours", 2, 5, [4, 4])
    assert ours["trusted_and_wrong"] == [1, 1] and (sim["method"], sim["pairs"]) == ("simulator-only", 1)
    code, out = run_cli(monkeypatch, capsys, "compare", *dirs)
    text = " ".join(out.split())
    assert code == 0 and "pair 1 of 2" in text and "pair 2 of 2" in text and "all 2 pairs" in text
    assert "only A failed trials 3" in text and "only B failed trials 2" in text
    assert "rod-in-box simulator-only: pooled over the 1 of 2 pairs that both ran it" in text
    assert "rod-in-box ours: pooled over" not in text  # both pairs ran ours
    assert text.count("trusted and wrong: Fisher on those steps") == 2  # each pair's caption names Fisher, the pool's the stratified test
    assert text.count("trusted and wrong: the exact test stratified by pair on those steps") == 1
    code, out = run_cli(monkeypatch, capsys, "compare", *dirs[:3])
    assert_one_line(code, out, 2, "in pairs", "got 3")


def test_the_table_gives_each_side_its_counts_and_names_its_test():
    from rich.console import Console

    from pipeline.commands.compare import _table

    right, wrong = step(PP, {SIM: False, PP: False}), step(PP, {SIM: False, PP: True})
    a = [trial(s, s != 10, 1.0, [wrong if s == 10 else right]) for s in (0, 10, 20, 30)]
    b = [trial(s, s not in (20, 30), 0.5, [right]) for s in (0, 10, 20, 30)]
    [row] = compare_trials(a, b)
    other = {**row, "method": "one-queue"}
    for pairs, test in ((False, "Fisher"), (True, "the exact test stratified by pair")):
        console = Console(width=300, record=True)
        console.print(_table("title", [row, other], pairs=pairs) if pairs else _table("title", [row, other]))
        raw = console.export_text().splitlines()
        lines = [" ".join(line.replace("│", " ").split()) for line in raw]
        # side, successes, trials it alone failed, trusted and wrong (another model right), median plan
        assert "rod-in-box ours A 3/4 1 1/4 (1) 1.000" in lines and "B 2/4 2 0/4 (0) 0.500" in lines
        p_line = f"p {row['success_p']:.2g} {row['trusted_and_wrong_p']:.2g}"
        assert lines[lines.index("B 2/4 2 0/4 (0) 0.500") + 1] == p_line
        assert raw[lines.index(p_line) + 1].startswith("├")  # a rule between one method's rows and the next's
        assert f"trusted and wrong: {test} on those steps" in " ".join(lines)


def test_pipe_compare_refuses_what_it_cannot_pair(tmp_path, monkeypatch, capsys):
    write_eval(tmp_path / "A", [trial(10, True, 1.0, [])])
    write_eval(tmp_path / "B", [trial(20, True, 1.0, [])])
    (tmp_path / "empty").mkdir()
    cases = [
        ((tmp_path / "nowhere", tmp_path / "A"), ("nowhere", "does not exist", "pipe eval")),
        ((tmp_path / "A", tmp_path / "empty"), ("empty", TRIALS, "pipe eval")),
        ((tmp_path / "A", tmp_path / "B"), ("share no trial", "--seed")),
    ]
    for (a, b), words in cases:
        code, out = run_cli(monkeypatch, capsys, "compare", str(a), str(b))
        assert_one_line(code, out, 2, *words)
    (tmp_path / "B" / TRIALS).write_text('{"task": "rod-in-box"}\n')  # a line its schema refuses
    code, out = run_cli(monkeypatch, capsys, "compare", str(tmp_path / "A"), str(tmp_path / "B"))
    assert_one_line(code, out, 2, TRIALS, "line 1")


@pytest.mark.parametrize("line", [b'{"seed": 1, "task": "\xff"}', b'{"seed": ' + b"1" * 5001 + b"}"])
def test_a_trial_line_not_utf8_or_with_a_huge_integer_is_refused(tmp_path, line):
    from pipeline.evaluate.compare import evaluation_trials
    from planner.errors import UserError

    (tmp_path / TRIALS).write_bytes(line + b"\n")
    with pytest.raises(UserError, match="line 1: not valid JSON"):
        evaluation_trials(tmp_path)

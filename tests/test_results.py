"""Evaluation statistics: Wilson intervals against textbook values, results per task and method,
time ratios, report.md's content, and the trials file (cut lines, duplicates, resume)."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import pytest
from safetensors.numpy import load_file, save_file

from pipeline.evaluate import runner
from pipeline.evaluate.report import report_markdown
from pipeline.evaluate.results import summarise, time_ratio, wilson_interval
from pipeline.runs.trials import TRIALS
from pipeline.seeds import job_seed
from planner.digest import sha256_file
from planner.mde import MDESet

Z95 = 1.959964


def wilson_by_quadratic(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson bounds as the roots p of (k/n - p)^2 = z^2 p (1 - p) / n, i.e.
    (1 + z^2/n) p^2 - (2 k/n + z^2/n) p + (k/n)^2 = 0 (a derivation independent of the code's form)."""
    ph = k / n
    a, b, c = 1 + z * z / n, -(2 * ph + z * z / n), ph * ph
    root = math.sqrt(b * b - 4 * a * c)
    return (-b - root) / (2 * a), (-b + root) / (2 * a)


# --- Wilson interval ------------------------------------------------------------------------------


@pytest.mark.parametrize(("k", "n", "lo", "hi"), [
    # textbook 95 % Wilson score intervals (e.g. Newcombe 1998; Brown, Cai & DasGupta 2001)
    (9, 10, 0.596, 0.982),
    (7, 10, 0.397, 0.892),
    (5, 10, 0.237, 0.763),
    (3, 5, 0.231, 0.882),
    (0, 10, 0.0, 0.278),  # upper = z^2 / (n + z^2) = 3.8415 / 13.8415
    (10, 10, 0.722, 1.0),  # lower = n / (n + z^2)
    (1, 1, 0.207, 1.0),
    (0, 1, 0.0, 0.793),
])
def test_wilson_interval_textbook_values(k, n, lo, hi):
    got = wilson_interval(k, n)
    assert got == pytest.approx((lo, hi), abs=5e-4)
    assert got == pytest.approx(wilson_by_quadratic(k, n), abs=1e-9)


def test_wilson_interval_edges_and_z():
    assert wilson_interval(0, 0) == (0.0, 1.0)  # no trials: nothing is known
    for n in range(1, 60):
        assert wilson_interval(0, n)[0] == 0.0 and 0.0 < wilson_interval(0, n)[1] < 1.0
        assert 0.0 < wilson_interval(n, n)[0] < 1.0 and wilson_interval(n, n)[1] == pytest.approx(1.0, abs=1e-12)
        assert wilson_interval(n, n)[1] <= 1.0
        for k in range(n + 1):
            lo, hi = wilson_interval(k, n)
            assert 0.0 <= lo <= k / n + 1e-12 and k / n - 1e-12 <= hi <= 1.0
    # z = 1, n = 4, k = 2: centre 0.5, half sqrt(1/16 + 1/64) / (1 + 1/4) = sqrt(5) / 10
    assert wilson_interval(2, 4, z=1.0) == pytest.approx((0.5 - math.sqrt(5) / 10, 0.5 + math.sqrt(5) / 10), abs=1e-12)
    # the default z is the 97.5 % normal quantile
    assert wilson_interval(3, 7) == pytest.approx(wilson_interval(3, 7, z=1.959964), abs=1e-12)


# --- results per task and method ------------------------------------------------------------------


def trial(task: str, method: str, seed: int, goal: bool, t: float, evals: dict | None = None, found: bool = True) -> dict:
    return {"task": task, "method": method, "seed": seed, "trial": seed, "goal_reached": goal, "plan_found": found,
            "planning_time_s": t, "model_evals": evals or {}, "plan": [], "executed": []}


def trials() -> list[dict]:
    box = "rod-in-box"
    return [
        trial("rod-in-drawer", "one-queue", 5, False, 0.5, found=False),
        trial(box, "ours", 30, True, 3.0),
        trial(box, "simulator-only", 20, True, 6.0, {"pick": {"simulator": 7}}),
        trial(box, "ours", 10, False, 1.0, {"pick": {"simulator": 2, "analytical-pick-place": 5}}),
        trial(box, "ours", 50, True, 10.0),
        trial(box, "ours", 20, True, 2.0, {"pick": {"simulator": 1}, "lift-and-drop": {"analytical-pick-place": 3}}),
        trial(box, "simulator-only", 10, True, 2.0, {"pick": {"simulator": 4}, "lift-and-drop": {"simulator": 6}}),
        trial(box, "ours", 40, False, 4.0, found=False),
    ]


def test_summarise_by_hand():
    res = summarise(trials())
    # canonical task and method order; only groups with trials
    assert list(res) == ["rod-in-box", "rod-in-drawer"]
    assert list(res["rod-in-box"]) == ["ours", "simulator-only"] and list(res["rod-in-drawer"]) == ["one-queue"]
    ours = res["rod-in-box"]["ours"]
    assert ours["seeds"] == [10, 20, 30, 40, 50]
    assert (ours["trials"], ours["plan_found"], ours["successes"]) == (5, 4, 3)
    assert ours["success_rate"] == 0.6
    assert ours["success_ci95"] == [0.2307, 0.8824]  # 3/5, Wilson, rounded to 4 places
    # times 1, 2, 3, 4, 10: median 3, mean 4, p90 (linear) at rank 0.9 * 4 = 3.6 -> 4 + 0.6 * 6 = 7.6
    assert ours["planning_time_s"] == pytest.approx({"median": 3.0, "p90": 7.6, "mean": 4.0}, abs=1e-12)
    assert ours["model_evals"] == {"analytical-pick-place": 8, "simulator": 3}
    assert list(ours["model_evals"]) == ["analytical-pick-place", "simulator"]
    assert ours["model_evals_per_trial"] == pytest.approx({"analytical-pick-place": 1.6, "simulator": 0.6})
    assert ours["model_evals_per_skill"] == {"pick": {"simulator": 3, "analytical-pick-place": 5},
                                             "lift-and-drop": {"analytical-pick-place": 3}}
    sim = res["rod-in-box"]["simulator-only"]
    assert sim["seeds"] == [10, 20] and sim["successes"] == 2 and sim["success_rate"] == 1.0
    assert sim["success_ci95"] == [0.3424, 1.0]  # 2/2: lower 2 / (2 + z^2) = 2 / 5.8415
    assert sim["planning_time_s"]["median"] == 4.0
    assert sim["model_evals"] == {"simulator": 17} and sim["model_evals_per_trial"] == {"simulator": 8.5}
    one = res["rod-in-drawer"]["one-queue"]
    assert (one["trials"], one["plan_found"], one["successes"], one["success_ci95"]) == (1, 0, 0, [0.0, 0.7935])
    assert one["model_evals"] == {} and one["planning_time_s"] == {"median": 0.5, "p90": 0.5, "mean": 0.5}
    assert summarise([]) == {}


def test_time_ratio():
    res = summarise(trials())
    assert time_ratio(res, "rod-in-box", "ours") == pytest.approx(3.0 / 4.0)
    assert time_ratio(res, "rod-in-box", "simulator-only") == 1.0
    assert time_ratio(res, "rod-in-box", "one-queue") is None  # method absent
    assert time_ratio(res, "rod-in-drawer", "one-queue") is None  # baseline absent
    assert time_ratio(res, "rod-in-space", "ours") is None
    assert time_ratio(res, "rod-in-box", "simulator-only", baseline="ours") == pytest.approx(4.0 / 3.0)
    fast = summarise([trial("rod-in-box", "ours", 1, True, 0.25), trial("rod-in-box", "simulator-only", 1, True, 0.5)])
    assert time_ratio(fast, "rod-in-box", "ours") == 0.5  # a baseline under 1 s is still a baseline
    zero = summarise([trial("rod-in-box", "ours", 1, True, 0.25), trial("rod-in-box", "simulator-only", 1, True, 0.0)])
    assert time_ratio(zero, "rod-in-box", "ours") is None  # no ratio to a zero time


def test_report_markdown_rows():
    res = summarise(trials())
    md = report_markdown(res, {"mdes": "runs/mdes", "seed": 7})
    lines = md.splitlines()
    assert lines[0] == "# Evaluation report"
    # the counts the tables hold: 5 trials of ours, 2 of simulator-only, 1 of one-queue
    assert ("MDEs: `runs/mdes`; trials per method and task: 1 to 5 (the directory keeps every trial run into it, "
            "more for some methods or tasks); base seed 7.") in md
    even = summarise([trial(task, m, s, True, 1.0) for task in ("rod-in-box", "rod-in-drawer")
                      for m in ("ours", "one-queue") for s in (1, 2, 3)])
    assert "; trials per method and task: 3; base seed 7." in report_markdown(even, {"mdes": "m", "seed": 7})
    assert lines.index("## rod-in-box") < lines.index("## rod-in-drawer")
    # ours: 4 of 5 plans, 3 successes [0.23, 0.88], median 3 s, p90 7.6 s, 3 / 4 of simulator-only;
    # evals per trial 8/5 and 3/5; the paper: 10/10 found, 9/10 succeeded, Wilson [0.596, 0.982]
    assert ("| ours | 4/5 | 0.60 | [0.23, 0.88] | 3.000 | 7.600 | 0.750 | analytical-pick-place 1.6, simulator 0.6 "
            "| 10/10 | 0.90 [0.60, 0.98] |") in lines
    assert "| simulator-only | 2/2 | 1.00 | [0.34, 1.00] | 4.000 | 5.600 | 1.000 | simulator 8.5 | 10/10 | 0.90 [0.60, 0.98] |" in lines
    # drawer, one-queue: no simulator-only to compare with, no model use; the paper's 8/10 found, 7/10 [0.397, 0.892]
    assert "| one-queue | 0/1 | 0.00 | [0.00, 0.79] | 0.500 | 0.500 | - | - | 8/10 | 0.70 [0.40, 0.89] |" in lines
    # one row per (task, method) in the results table, and one in the model-use table beneath it
    results_rows = [line for line in lines if line.startswith("| ") and line.count("|") == 11
                    and not line.startswith("| method")]
    use_rows = [line for line in lines if line.startswith("| ") and line.count("|") == 7
                and not line.startswith("| method")]
    assert len(results_rows) == 3 and len(use_rows) == 3
    assert any("| of those, another model right |" in line for line in lines if line.startswith("| method"))


def test_report_markdown_paper_columns_for_a_method_without_paper_numbers():
    res = summarise([trial("rod-in-box", "random-model", 1, True, 1.0)])
    md = report_markdown(res, {})
    assert "| random-model | 1/1 | 1.00 | [0.21, 1.00] | 1.000 | 1.000 | - | - | 10/10 | 0.40 [0.17, 0.69] |" in md


def test_report_markdown_names_each_dmax_rule():
    res = summarise([trial("rod-in-box", "ours", 1, True, 1.0)])

    def header(dmax: str, precision: float | None = 0.95) -> str:
        meta = {"mdes": "m", "seed": 0, "deviation": "contact", "dmax": dmax, "dmax_precision": precision}
        return report_markdown(res, meta).splitlines()[2]

    assert header("paper", None).startswith("MDEs: `m` (labels: the `contact` deviation; dmax appendix Table 5); ")
    assert "; dmax chosen on validation data for precision 0.95); " in header("data")
    assert ("; dmax chosen on validation data for precision 0.9, above the tolerance only on >= 10 accepted); "
            in header("capped", 0.9))
    assert ("; dmax chosen on validation data for precision 0.95, above the tolerance only on >= 20 accepted, below "
            "every row only on wrong rows beyond chance (p < 0.05)); ") in header("tested")


def test_report_markdown_model_use_and_the_models_verdicts_by_hand():
    pick = {"skill": "pick", "model": "analytical-pick-place", "params": [0.0]}

    def executed(model: str, fast_wrong: bool) -> dict:
        return {"model": model, "models": {"simulator": {"wrong": False}, "analytical-pick-place": {"wrong": fast_wrong}}}

    ours = {**trial("rod-in-box", "ours", 1, True, 1.0),
            "plan": [pick, {**pick, "model": "simulator"}, {**pick, "skill": "lift-and-drop"}],
            # planned with the fast model and wrong where the simulator was right; the fast model right twice
            # on steps planned with the simulator
            "executed": [executed("analytical-pick-place", True), executed("simulator", False),
                         executed("simulator", False)]}
    md = report_markdown(summarise([ours, trial("rod-in-box", "simulator-only", 1, True, 2.0)]), {})
    lo, hi = wilson_by_quadratic(1, 3)
    assert ("| ours | lift-and-drop: analytical-pick-place 100%; pick: analytical-pick-place 50%, simulator 50% | 3 | "
            f"1/3 = 0.333 [{lo:.3f}, {hi:.3f}] | 1 | 2/2 = 1.000 |") in md.splitlines()
    assert "| simulator-only | - | 0 | - | - | - |" in md.splitlines()
    assert "## Learned preconditions on the held-out test episodes" not in md


def test_report_markdown_lists_the_test_split_preconditions_of_the_pairs_that_have_them():
    res = summarise([trial("rod-in-box", "ours", 1, True, 1.0)])
    tested = {"n_judged": 5, "trusted": 4, "trusted_and_wrong": 1, "distrusted_and_right": 0}
    metrics = {"pick__simulator": {"test_preconditions": tested, "dmax": {"rod-in-box": 0.03, "rod-in-drawer": 0.0251}},
               "lift-and-drop__simulator": {"test_preconditions": tested},
               "pick__analytical-pick-place": {"test_preconditions": None}}
    lines = report_markdown(res, {"mde_metrics": metrics}).splitlines()
    at = lines.index("## Learned preconditions on the held-out test episodes")
    assert lines[at + 4:at + 6] == ["| lift-and-drop__simulator |  | 5 | 4 | 1 | 0 |",
                                    "| pick__simulator | rod-in-box 0.030, rod-in-drawer 0.025 | 5 | 4 | 1 | 0 |"]
    assert lines[at + 6] == ""


# --- trials file: cut lines, duplicates, resume ----------------------------------------------------


def test_a_cut_last_line_is_dropped_before_appending_and_whole_files_are_left_alone(tmp_path):
    from pipeline.runs.trials import drop_cut_line

    drop_cut_line(tmp_path)  # no trials yet
    assert not (tmp_path / TRIALS).exists()
    for whole in (b"", b'{"a": 1}\n{"b": 2}\n'):
        (tmp_path / TRIALS).write_bytes(whole)
        before = (tmp_path / TRIALS).stat().st_ino
        drop_cut_line(tmp_path)
        assert (tmp_path / TRIALS).read_bytes() == whole and (tmp_path / TRIALS).stat().st_ino == before  # not rewritten
    for cut, kept in ((b'{"a": 1}\n{"b": ', b'{"a": 1}\n'), (b'{"a', b"")):
        (tmp_path / TRIALS).write_bytes(cut)
        drop_cut_line(tmp_path)
        assert (tmp_path / TRIALS).read_bytes() == kept


def test_write_outputs_skips_a_cut_last_line(tmp_path):
    ts = trials()
    text = "".join(json.dumps(t) + "\n" for t in ts) + '{"task": "rod-in-box", "meth'
    (tmp_path / TRIALS).write_text(text)
    res = runner.write_outputs(tmp_path, {"mdes": "m", "seed": 0})
    ours = res["rod-in-box"]["ours"]
    assert ours["trials"] == 5 and ours["successes"] == 3
    assert ours["planning_time_s"]["median"] == 3.0  # times 1, 2, 3, 4, 10
    assert json.loads((tmp_path / "results.json").read_text()) == res
    assert "| ours | 4/5 | 0.60 |" in (tmp_path / "report.md").read_text()
    for plot in ("success.png", "planning_time.png", "model_use.png"):
        assert (tmp_path / "plots" / plot).stat().st_size > 1000


def test_a_trial_recorded_twice_is_refused_naming_both_lines(tmp_path):
    """A resume never runs a recorded trial again, so a second line of one trial is two files put
    together: neither line is chosen silently, whether or not the two agree."""
    from pipeline.runs.trials import read_trials
    from planner.errors import UserError

    ts = trials()
    for again in (dict(ts[1], goal_reached=False, planning_time_s=30.0), dict(ts[1])):
        (tmp_path / TRIALS).write_text("".join(json.dumps(t) + "\n" for t in ts + [again]))
        with pytest.raises(UserError, match=rf"line {len(ts) + 1}: the ours trial of rod-in-box from seed "
                                             rf"{ts[1]['seed']} is already on line 2; delete"):
            read_trials(tmp_path)
    (tmp_path / TRIALS).write_text("".join(json.dumps(t) + "\n" for t in ts + [dict(ts[1], method="simulator-only")]))
    assert len(read_trials(tmp_path)) == len(ts) + 1  # the same seed by another method is another trial


def fake_eval(tmp_path, monkeypatch) -> tuple[runner.EvalRequest, list, list[int]]:
    """An EvalRequest of 3 trials x 2 methods whose trials are stand-ins (no world), logging what ran."""
    from mde_helpers import write_hand_mdes

    mdes = write_hand_mdes(tmp_path / "MDES", "rod-in-box")  # a planner refuses fewer pairs
    ran: list[tuple[str, int]] = []

    def fake_trial(spec):
        ran.append((spec.method, spec.trial))
        # a line as run_trial writes it: its trial index beside its held-out seed
        return dict(trial(spec.task, spec.method, spec.seed, spec.trial % 2 == 0, 1.0 + spec.trial), trial=spec.trial)

    monkeypatch.setattr(runner, "run_trial", fake_trial)
    req = runner.EvalRequest("rod-in-box", mdes, 3, tmp_path / "EVAL", methods=("ours", "simulator-only"), seed=4)
    seeds = [job_seed(4, "eval", "rod-in-box", i) for i in range(3)]
    return req, ran, seeds


def test_the_mde_digest_follows_what_the_planner_loads_and_nothing_else(tmp_path, monkeypatch):
    """A retraining that gives the same weights and thresholds resumes an evaluation; other weights or
    another dmax do not."""
    req, _, _ = fake_eval(tmp_path, monkeypatch)

    def digest() -> str:
        return runner.mdes_digest(MDESet.load(req.mdes_dir, "rod-in-box"))

    before = digest()
    pair = req.mdes_dir / "pick__simulator"
    meta = json.loads((pair / "meta.json").read_text())

    def edit(**changes) -> None:
        (pair / "meta.json").write_text(json.dumps({**meta, **changes}))

    shutil.copy(pair / "weights.safetensors", pair / "last.safetensors")
    sha = meta["weights"]["sha256"]["weights.safetensors"]
    edit(deviation="paper", dataset_hash="a" * 64, hyperparameters={"lr": 0.1}, metrics={"warnings": ["retrained"]},
         weights={**meta["weights"], "sha256": {"weights.safetensors": sha, "last.safetensors": sha}})
    assert digest() == before  # the training's records and its last epoch's weights: not planned with
    edit(dmax={"rod-in-box": 0.029})
    assert digest() != before
    edit()
    assert digest() == before
    tensors = load_file(str(pair / "weights.safetensors"))
    tensors["2.bias"] = tensors["2.bias"] + 1e-3  # the output's bias moved by a millimetre
    save_file(tensors, str(pair / "weights.safetensors"))
    edit(weights={**meta["weights"], "sha256": {"weights.safetensors": sha256_file(pair / "weights.safetensors")}})
    assert digest() != before


def test_the_reports_settings_are_those_the_mdes_were_trained_with(tmp_path, monkeypatch):
    req, _, _ = fake_eval(tmp_path, monkeypatch)
    assert runner.mde_settings(req.mde_set) == {}  # made by hand: no training recorded
    metrics = {"test_preconditions": {}, "warnings": []}
    for i, pair in enumerate(sorted(req.mdes_dir.iterdir())):
        meta = json.loads((pair / "meta.json").read_text())
        meta.update(deviation="contact", hyperparameters={"dmax": "tested", "dmax_precision": 0.9},
                    metrics=metrics if i < 2 else None)
        (pair / "meta.json").write_text(json.dumps(meta))
    got = runner.mde_settings(MDESet.load(req.mdes_dir, "rod-in-box"))
    assert got == {"deviation": "contact", "dmax": "tested", "dmax_precision": 0.9,
                   "mde_metrics": {"lift-and-drop__analytical-pick-place": metrics, "lift-and-drop__simulator": metrics}}
    for pair in req.mdes_dir.iterdir():  # trained before the deviation was recorded: the paper's
        meta = json.loads((pair / "meta.json").read_text())
        meta.pop("deviation")
        meta["hyperparameters"] = {}
        (pair / "meta.json").write_text(json.dumps(meta))
    got = runner.mde_settings(MDESet.load(req.mdes_dir, "rod-in-box"))
    assert (got["deviation"], got["dmax"], got["dmax_precision"]) == ("paper", "paper", None)


def test_eval_specs_use_held_out_seeds(tmp_path, monkeypatch):
    req, _, seeds = fake_eval(tmp_path, monkeypatch)
    assert len(set(seeds)) == 3
    assert not set(seeds) & {job_seed(4, "collect", "rod-in-box", i) for i in range(1000)}
    # every method plans from the same starts, in trial order
    assert [(s.method, s.trial, s.seed) for s in req.specs()] == [
        (m, i, seeds[i]) for i in range(3) for m in ("ours", "simulator-only")]


def test_job_seeds_stay_those_the_published_results_were_made_with():
    """docs/results.md's episodes and trials start from these seeds: a change would quietly make its
    figures irreproducible."""
    assert [job_seed(0, "collect", "rod-in-box", i) for i in range(3)] == [1839233791, 872880836, 2018726115]
    assert job_seed(0, "eval", "rod-in-box", 0) == 238126281
    assert (job_seed(7, "collect", "rod-in-drawer", 5), job_seed(7, "eval", "rod-in-drawer", 5)) == (1813642217,
                                                                                                  1353188093)
    assert max(job_seed(s, "eval", t, i) for s in range(3) for t in ("rod-in-box", "rod-in-drawer")
               for i in range(200)) < 2**31  # what every seed consumer takes


def test_evaluate_resumes_only_the_missing_trials(tmp_path, monkeypatch):
    req, ran, seeds = fake_eval(tmp_path, monkeypatch)
    out = req.out
    # a first run killed after three trials (it recorded its identity before the first)
    out.mkdir()
    runner.check_identity(out, req, set())
    (out / TRIALS).write_text("".join(json.dumps(runner.run_trial(s)) + "\n" for s in req.specs()[:3]))
    ran.clear()

    class Progress:
        def __init__(self) -> None:
            self.lines: list[str] = []

        def start(self, label: str, total: int) -> None:
            self.lines.append(f"{label} / {total}")

        def advance(self, info: str = "") -> None:
            self.lines.append(info)

    progress = Progress()
    res = runner.evaluate(req, progress=progress)
    assert ran == [("simulator-only", 1), ("ours", 2), ("simulator-only", 2)]
    # the goals counted are this run's: trial 1 failed, trial 2 succeeded for both methods
    assert progress.lines == ["eval rod-in-box / 3", "simulator-only: goal 0 so far", "ours: goal 1 so far",
                              "simulator-only: goal 2 so far"]
    assert res["rod-in-box"]["ours"]["seeds"] == sorted(seeds) == res["rod-in-box"]["simulator-only"]["seeds"]
    assert res["rod-in-box"]["ours"]["successes"] == 2  # trials 0 and 2
    # everything done: a rerun runs nothing and changes nothing
    ran.clear()
    before = (out / TRIALS).read_text()
    assert runner.evaluate(req) == res and ran == []
    assert (out / TRIALS).read_text() == before


def test_an_evaluation_checks_each_mde_meta_once(tmp_path, monkeypatch):
    """The request loads the MDE set, and eval.json's digest and report.md's settings come from it:
    each meta.json is read and checked once per evaluation, not again by every consumer."""
    import planner.mde

    reads: list[str] = []
    real = planner.mde.read_meta
    monkeypatch.setattr(planner.mde, "read_meta", lambda d: reads.append(Path(d).name) or real(d))
    req, _, _ = fake_eval(tmp_path, monkeypatch)
    runner.evaluate(req)
    assert sorted(reads) == sorted(p.name for p in req.mdes_dir.iterdir())
    info = json.loads((req.out / runner.EVAL_INFO).read_text())
    assert info["tasks"]["rod-in-box"]["mdes_digest"] == runner.mdes_digest(req.mde_set)


def test_evaluate_after_a_cut_line_keeps_every_new_trial(tmp_path, monkeypatch):
    req, ran, seeds = fake_eval(tmp_path, monkeypatch)
    out = req.out
    lines = [json.dumps(runner.run_trial(s)) for s in req.specs()[:3]]
    out.mkdir()
    runner.check_identity(out, req, set())  # as the first run did before its first trial
    (out / TRIALS).write_text(lines[0] + "\n" + lines[1] + "\n" + lines[2][:25])  # killed mid-write
    ran.clear()
    res = runner.evaluate(req)
    assert ran == [("ours", 1), ("simulator-only", 1), ("ours", 2), ("simulator-only", 2)]
    assert res["rod-in-box"]["ours"]["seeds"] == sorted(seeds) == res["rod-in-box"]["simulator-only"]["seeds"]
    # the cut line was dropped before appending: every line of the file is whole again
    assert all(json.loads(x) for x in (out / TRIALS).read_text().splitlines())


def test_a_whole_line_that_does_not_parse_is_refused_not_skipped(tmp_path):
    from pipeline.runs.trials import read_trials
    from planner.errors import UserError

    ts = [json.dumps(t) for t in trials()]
    (tmp_path / TRIALS).write_text(ts[0] + "\n" + ts[1][:25] + "\n" + ts[2] + "\n")  # damage, not a cut
    with pytest.raises(UserError, match="line 2: not valid JSON"):
        read_trials(tmp_path)


# --- model use and the judged executed steps, by hand ------------------------------------------------


def test_model_use_is_the_share_of_plan_steps_per_skill():
    from pipeline.evaluate.results import model_use

    step = lambda skill, model: {"skill": skill, "model": model, "params": [0.0]}  # noqa: E731
    ts = [{"plan": [step("pick", "simulator"), step("lift-and-drop", "analytical-pick-place")]},
          {"plan": [step("pick", "analytical-pick-place"), step("lift-and-drop", "analytical-pick-place")]},
          {"plan": [step("pick", "analytical-pick-place")]},
          {"plan": []}]
    assert model_use(ts) == {"lift-and-drop": {"analytical-pick-place": 1.0},
                             "pick": {"analytical-pick-place": 2 / 3, "simulator": 1 / 3}}


def test_judged_steps_count_trusted_and_wrong_and_distrusted_and_right_by_hand():
    from pipeline.evaluate.results import judged_steps

    def s(model, **wrong):
        return {"model": model, "models": {m.replace("_", "-"): {"wrong": w} for m, w in wrong.items()}}

    # RodInDrawer's models, slowest first: simulator, analytical-drawer, analytical-pick-place
    steps = [
        s("simulator", simulator=False, analytical_drawer=False, analytical_pick_place=True),  # 2 faster: 1 right
        s("analytical-drawer", simulator=False, analytical_drawer=True, analytical_pick_place=False),  # wrong; 1 right
        s("analytical-pick-place", simulator=False, analytical_drawer=False, analytical_pick_place=False),  # none faster
        s("simulator", simulator=True),  # wrong; 2 faster without verdicts: counted, never right
    ]
    got = judged_steps([{"executed": steps[:3]}, {"executed": steps[3:]}], "rod-in-drawer")
    assert got == {
        "executed_steps": 4, "trusted_and_wrong": 2, "trusted_and_wrong_rate": 0.5,
        "trusted_and_wrong_ci95": [0.15, 0.85],  # Wilson 2/4: 0.5 -+ 0.349962, to 4 places
        "trusted_and_wrong_avoidable": 1,  # the drawer model's step (the simulator was right); not the last
        "distrusted_faster": 5, "distrusted_and_right": 2, "distrusted_and_right_rate": 0.4,
        "per_model": {"analytical-drawer": {"steps": 1, "wrong": 1}, "analytical-pick-place": {"steps": 1, "wrong": 0},
                      "simulator": {"steps": 2, "wrong": 1}},
    }
    none = judged_steps([{"executed": []}], "rod-in-drawer")
    assert none["executed_steps"] == 0 and none["trusted_and_wrong_rate"] is None
    assert none["distrusted_and_right_rate"] is None and none["trusted_and_wrong_ci95"] == [0.0, 1.0]

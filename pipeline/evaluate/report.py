"""report.md: the evaluation tables beside the paper's real-robot numbers."""

from __future__ import annotations

from pipeline.evaluate.paper import PAPER_RESULTS, PAPER_TRIALS
from pipeline.evaluate.results import time_ratio, wilson_interval
from pipeline.train.dmax import dmax_rule


def _pct(x: float) -> str:
    return f"{x:.2f}"


def _test_split_section(pairs: dict) -> list[str]:
    """The learned preconditions on the held-out test episodes (from each MDE's meta.json)."""
    rows = [(name, m) for name, m in sorted(pairs.items()) if m.get("test_preconditions")]
    if not rows:
        return []
    out = ["## Learned preconditions on the held-out test episodes", "",
           "| pair | dmax per task | test rows | trusted | trusted and wrong | distrusted and right |",
           "|---|---|---|---|---|---|"]
    for name, m in rows:
        t = m["test_preconditions"]
        dmax = ", ".join(f"{task} {v:.3f}" for task, v in (m.get("dmax") or {}).items())
        out.append(f"| {name} | {dmax} | {t['n_judged']} | {t['trusted']} | {t['trusted_and_wrong']} | "
                   f"{t['distrusted_and_right']} |")
    return out + ["", "Test splits hold a few episodes each at the paper's size; the executed steps above "
                  "are the larger sample.", ""]


def report_markdown(results: dict, meta: dict) -> str:
    lines = ["# Evaluation report", ""]
    trained = ""
    if meta.get("deviation"):
        rule = dmax_rule(meta["dmax"], meta["dmax_precision"])
        trained = f" (labels: the `{meta['deviation']}` deviation; dmax {rule})"
    # the trials the tables count, which a directory resumed with other --trials or --methods may hold unevenly
    counts = sorted({r["trials"] for per in results.values() for r in per.values()}) or [0]
    trials = str(counts[0]) if len(counts) == 1 else (f"{counts[0]} to {counts[-1]} (the directory keeps every "
                                                      "trial run into it, more for some methods or tasks)")
    mdes = "none (the baselines alone)" if meta.get("mdes") is None else f"`{meta['mdes']}`{trained}"
    lines.append(f"MDEs: {mdes}; trials per method and task: {trials}; base seed "
                 f"{meta.get('seed')}. Every method plans from the same held-out starts (seeds), and success "
                 f"is judged on the world's true poses after executing the plan (the target rod lying flat "
                 f"inside the box or the open drawer).")
    lines.append("")
    for task, per in results.items():
        lines += [f"## {task}", "",
                  "| method | plan found | success | 95 % CI | median plan time (s) | p90 (s) | time / simulator-only "
                  "| model evals per trial | paper: found | paper: success (95 % CI) |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for method, r in per.items():
            ratio = time_ratio(results, task, method)
            evals = ", ".join(f"{m} {v:.1f}" for m, v in r["model_evals_per_trial"].items() if v) or "-"
            paper = PAPER_RESULTS.get(task, {}).get(method)
            if paper:
                lo, hi = wilson_interval(paper[1], PAPER_TRIALS)
                p_found, p_succ = f"{paper[0]}/{PAPER_TRIALS}", f"{paper[1] / PAPER_TRIALS:.2f} [{lo:.2f}, {hi:.2f}]"
            else:
                p_found = p_succ = "-"
            lines.append(
                f"| {method} | {r['plan_found']}/{r['trials']} | {_pct(r['success_rate'])} | "
                f"[{r['success_ci95'][0]:.2f}, {r['success_ci95'][1]:.2f}] | {r['planning_time_s']['median']:.3f} | "
                f"{r['planning_time_s']['p90']:.3f} | {'-' if ratio is None else f'{ratio:.3f}'} | {evals} | "
                f"{p_found} | {p_succ} |")
        lines.append("")
        lines += ["Model use and the models' verdicts on the executed steps (a model is wrong when its prediction "
                  "from the observed state before a step puts a rod on another support than observed after it, "
                  "or misses by the task's tolerance):", "",
                  "| method | steps planned per model, by skill | executed steps | planned-with model wrong "
                  "(trusted and wrong) | of those, another model right | faster models right (distrusted and right) |",
                  "|---|---|---|---|---|---|"]
        for method, r in per.items():
            use = "; ".join(f"{skill}: " + ", ".join(f"{m} {v:.0%}" for m, v in shares.items())
                            for skill, shares in r.get("model_use_per_skill", {}).items()) or "-"
            j = r.get("judged", {})
            tw = "-" if j.get("trusted_and_wrong_rate") is None else (
                f"{j['trusted_and_wrong']}/{j['executed_steps']} = {j['trusted_and_wrong_rate']:.3f} "
                f"[{j['trusted_and_wrong_ci95'][0]:.3f}, {j['trusted_and_wrong_ci95'][1]:.3f}]")
            dr = "-" if j.get("distrusted_and_right_rate") is None else (
                f"{j['distrusted_and_right']}/{j['distrusted_faster']} = {j['distrusted_and_right_rate']:.3f}")
            avoidable = "-" if j.get("trusted_and_wrong_rate") is None else str(j["trusted_and_wrong_avoidable"])
            lines.append(f"| {method} | {use} | {j.get('executed_steps', 0)} | {tw} | {avoidable} | {dr} |")
        lines.append("")
    lines += _test_split_section(meta.get("mde_metrics") or {})
    lines += ["The paper's numbers are real-robot results with 10 trials per method (the authors' public data); "
              "their intervals are wide, so compare rates with that spread in mind.", "",
              "Plots: `plots/success.png`, `plots/planning_time.png`, `plots/model_use.png`.", ""]
    return "\n".join(lines)

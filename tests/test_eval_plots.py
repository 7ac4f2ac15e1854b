"""The evaluation's plots (pipeline.evaluate.plots), read back from the drawn figures: success with
its Wilson interval, planning time per method, and each model's share of the evaluations per skill."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.patches import Rectangle

from pipeline.evaluate import plots

BOX, DRAWER = "rod-in-box", "rod-in-drawer"
SIM, APP, DRW = "simulator", "analytical-pick-place", "analytical-drawer"


@pytest.fixture
def drawn(monkeypatch):
    figures = []
    monkeypatch.setattr(plots, "save_figure", lambda fig, path: figures.append((fig, path)))
    return figures


def in_one_row(fig) -> bool:
    """The figure's panels side by side, left to right in the order drawn."""
    return [a.get_subplotspec().get_geometry() for a in fig.axes] == [(1, len(fig.axes), i, i)
                                                                    for i in range(len(fig.axes))]


def bars(ax) -> list[tuple[float, float, float]]:
    """(x centre, bottom, height) of each bar."""
    return [(round(p.get_x() + p.get_width() / 2, 9), p.get_y(), p.get_height())
            for p in ax.patches if isinstance(p, Rectangle)]


RESULTS = {
    BOX: {"ours": {"success_rate": 0.75, "success_ci95": [0.5, 0.9], "trials": 4,
                   "model_evals_per_skill": {"pick": {SIM: 10, APP: 30}, "lift-and-drop": {APP: 8}}},
          "simulator-only": {"success_rate": 0.5, "success_ci95": [0.2, 0.8], "trials": 4,
                             "model_evals_per_skill": {"lift-and-drop": {SIM: 6}, "pick": {SIM: 20}}}},
    DRAWER: {"ours": {"success_rate": 1.0, "success_ci95": [0.7, 1.0], "trials": 2,
                      "model_evals_per_skill": {"open-drawer": {DRW: 3, SIM: 1}, "pick": {}}}},
}


def test_success_is_a_bar_per_method_with_its_wilson_interval(drawn, tmp_path):
    plots.plot_success(RESULTS, tmp_path / "success.png")
    (fig, path), = drawn
    assert path == tmp_path / "success.png"
    assert tuple(fig.get_size_inches()) == pytest.approx((9.0, 3.6))  # 4.5 inches per task
    assert in_one_row(fig)
    box, drawer = fig.axes
    assert [a.get_title() for a in fig.axes] == [f"{BOX}: success (95 % Wilson)", f"{DRAWER}: success (95 % Wilson)"]
    assert box.get_ylabel() == "success rate" and box.get_ylim() == (0, 1.05)
    assert bars(box) == [(0, 0, 0.75), (1, 0, 0.5)] and bars(drawer) == [(0, 0, 1.0)]
    assert [t.get_text() for t in box.get_xticklabels()] == ["ours", "simulator-only"]
    errorbar, container = box.containers  # the error bars, then the bars they belong to
    assert container.errorbar is errorbar
    segments = np.array(errorbar.lines[2][0].get_segments())
    np.testing.assert_allclose(segments, [[[0, 0.5], [0, 0.9]], [[1, 0.2], [1, 0.8]]])


def test_planning_time_is_a_box_per_method_of_its_own_trials(drawn, tmp_path):
    trials = [{"task": BOX, "method": "ours", "planning_time_s": t} for t in (1.0, 2.0, 3.0)] + [
        {"task": BOX, "method": "simulator-only", "planning_time_s": t} for t in (10.0, 30.0)] + [
        {"task": DRAWER, "method": "ours", "planning_time_s": 5.0}]
    plots.plot_planning_time(trials, RESULTS, tmp_path / "time.png")
    (fig, _), = drawn
    assert tuple(fig.get_size_inches()) == pytest.approx((9.0, 3.6)) and in_one_row(fig)
    box, drawer = fig.axes
    assert box.get_title() == f"{BOX}: planning time" and box.get_yscale() == "log"
    assert box.get_ylabel() == "seconds (log)"
    medians = [line.get_ydata()[0] for line in box.lines if line.get_color() == "C1"]  # boxplot's median lines
    assert medians == [2.0, 20.0]
    assert [t.get_text() for t in box.get_xticklabels()] == ["ours", "simulator-only"]
    assert [line.get_ydata()[0] for line in drawer.lines if line.get_color() == "C1"] == [5.0]


def test_model_use_stacks_each_models_share_per_method_and_skill_with_evaluations_per_trial_on_top(drawn,
                                                                                                   tmp_path):
    plots.plot_model_use(RESULTS, tmp_path / "use.png")
    (fig, _), = drawn
    box, drawer = fig.axes
    assert tuple(fig.get_size_inches()) == pytest.approx((11.0, 4.2))  # at least 5.5 inches per task
    assert in_one_row(fig)
    # skills in the task's order, whatever order the results list them in
    labels = [t.get_text() for t in box.get_xticklabels()]
    assert labels == ["ours\npick", "ours\nlift-and-drop", "simulator-only\npick", "simulator-only\nlift-and-drop"]
    # the models in planner.constants' order, each stacked on the ones before
    assert bars(box) == [(0, 0, 0.25), (1, 0, 0.0), (2, 0, 1.0), (3, 0, 1.0),  # simulator
                         (0, 0.25, 0.75), (1, 0, 1.0), (2, 1.0, 0.0), (3, 1.0, 0.0)]  # analytical pick-place
    assert [(t.get_position(), t.get_text()) for t in box.texts] == [
        ((0, 1.01), "10"), ((1, 1.01), "2"), ((2, 1.01), "5"), ((3, 1.01), "2")]  # evaluations / trials
    assert box.get_legend_handles_labels()[1] == [SIM, APP] and box.get_ylim() == (0, 1.12)
    assert box.get_ylabel() == "share of model evaluations"
    assert box.get_title() == f"{BOX}: model use per skill (evaluations per trial on top)"
    # a skill no trial evaluated a model for is drawn empty, with 0 on top
    assert [t.get_text() for t in drawer.get_xticklabels()] == ["ours\nopen-drawer", "ours\npick"]
    assert bars(drawer) == [(0, 0, 0.25), (1, 0, 0.0), (0, 0.25, 0.75), (1, 0, 0.0)]
    assert [t.get_text() for t in drawer.texts] == ["2", "0"]
    assert drawer.get_legend_handles_labels()[1] == [SIM, DRW]


def test_model_use_widens_every_panel_for_the_task_with_the_most_bars(drawn, tmp_path):
    use = {"trials": 1, "model_evals_per_skill": {"pick": {SIM: 1}, "lift-and-drop": {SIM: 1}}}
    results = {BOX: {f"method-{k}": use for k in range(7)}, DRAWER: {"ours": use}}  # 14 bars and 2
    plots.plot_model_use(results, tmp_path / "use.png")
    (fig, _), = drawn
    assert tuple(fig.get_size_inches()) == pytest.approx((2 * 7.0, 4.2))  # half an inch per bar, per task
    assert len(bars(fig.axes[0])) == 14 and len(bars(fig.axes[1])) == 2


def test_model_use_without_any_evaluation_has_no_legend(drawn, tmp_path):
    plots.plot_model_use({BOX: {"ours": {"trials": 3, "model_evals_per_skill": {"pick": {}}}}}, tmp_path / "u.png")
    (fig, _), = drawn
    (ax,) = fig.axes
    assert ax.get_legend() is None and bars(ax) == [] and [t.get_text() for t in ax.texts] == ["0"]
    assert tuple(fig.get_size_inches()) == pytest.approx((5.5, 4.2))


def test_a_figure_is_saved_as_a_png_whole(tmp_path):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(2, 1))
    fig.add_subplot(1, 1, 1).plot([0, 1], [0, 1])
    plots.save_figure(fig, tmp_path / "f.png")
    assert (tmp_path / "f.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in tmp_path.iterdir()] == ["f.png"]  # no temporary left

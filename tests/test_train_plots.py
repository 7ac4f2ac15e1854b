"""An MDE's learning curve read back from its figure: the train and validation losses per epoch,
the best epoch marked, a log scale, and a PNG written whole."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.figure import Figure

from pipeline.train.plots import plot_learning_curve


@pytest.fixture
def drawn(monkeypatch):
    figures: list[Figure] = []
    save = Figure.savefig

    def keep(fig, f, **kw):
        figures.append(fig)
        return save(fig, f, **kw)

    monkeypatch.setattr(Figure, "savefig", keep)
    return figures


def test_the_curve_shows_both_losses_per_epoch_and_the_best_epoch(tmp_path, drawn):
    path = tmp_path / "plots" / "pick__simulator.png"
    path.parent.mkdir()
    plot_learning_curve([1.0, 0.5, 0.25, 0.3], [2.0, 1.0, 0.8], 3, path, title="pick__simulator")
    png = path.read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and list(tmp_path.glob("plots/*")) == [path]
    assert int.from_bytes(png[16:20], "big") == 600  # 6 x 4 inches at 100 dpi
    assert int.from_bytes(png[20:24], "big") == 400
    [fig] = drawn
    [ax] = fig.axes
    assert ax.get_subplotspec().get_geometry() == (1, 1, 0, 0)  # one plot over the whole figure
    train, val, best = ax.get_lines()
    assert train.get_label() == "train" and list(train.get_xdata()) == [1, 2, 3, 4]
    assert list(train.get_ydata()) == [1.0, 0.5, 0.25, 0.3]
    assert val.get_label() == "val" and list(val.get_xdata()) == [1, 2, 3] and list(val.get_ydata()) == [2.0, 1.0, 0.8]
    assert best.get_label() == "best (epoch 3)" and np.all(np.asarray(best.get_xdata()) == 3)
    assert ax.get_yscale() == "log" and ax.get_title() == "pick__simulator" and ax.get_xlabel() == "epoch"
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["train", "val", "best (epoch 3)"]


def test_without_validation_rows_or_a_best_epoch_only_the_train_loss_is_drawn(tmp_path, drawn):
    plot_learning_curve([1.0, 0.5], [], None, tmp_path / "curve.png")
    [line] = drawn[0].axes[0].get_lines()
    assert line.get_label() == "train" and (tmp_path / "curve.png").stat().st_size > 0

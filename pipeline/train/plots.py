"""Learning-curve plots, drawn with the Agg canvas directly (no pyplot, no global backend state)."""

from __future__ import annotations

import os
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from pipeline.atomic import atomic_output


def plot_learning_curve(
    train_loss: list[float], val_loss: list[float], best_epoch: int | None, path: str | os.PathLike, title: str = ""
) -> None:
    """Train/val loss (standardised units) per epoch, the best epoch marked; written atomically as PNG."""
    fig = Figure(figsize=(6, 4), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    epochs = range(1, len(train_loss) + 1)
    ax.plot(epochs, train_loss, label="train")
    if val_loss:
        ax.plot(range(1, len(val_loss) + 1), val_loss, label="val")
    if best_epoch is not None:
        ax.axvline(best_epoch, color="k", linestyle="--", linewidth=1, label=f"best (epoch {best_epoch})")
    ax.set_xlabel("epoch")
    ax.set_ylabel("asymmetric loss (standardised)")
    ax.set_yscale("log")
    ax.set_title(title)
    ax.legend()
    fig.tight_layout()
    with atomic_output(Path(path)) as f:
        fig.savefig(f, format="png")

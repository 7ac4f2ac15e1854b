"""The MDE network and its input/target scalers (paper appendix §7.3, Table 4)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from planner.constants import MDE_HIDDEN, MDE_LAYERS
from planner.mde_meta import MIN_STD


def make_mlp(in_dim: int, hidden: int = MDE_HIDDEN, layers: int = MDE_LAYERS) -> nn.Sequential:
    """Linear(in, h)-ReLU-[Linear(h, h)-ReLU]*(layers-1)-Linear(h, 1).

    No dropout (the original's Dropout(0.5) is left out: early stopping does the regularising).
    Parameter names are `<index>.weight` / `<index>.bias`, which the numpy inference relies on. The
    shape comes from a checked TrainConfig or meta.json (at least 1 of each).
    """
    mods: list[nn.Module] = [nn.Linear(in_dim, hidden), nn.ReLU()]
    for _ in range(layers - 1):
        mods += [nn.Linear(hidden, hidden), nn.ReLU()]
    mods.append(nn.Linear(hidden, 1))
    return nn.Sequential(*mods)


@dataclass(frozen=True)
class Scaler:
    """Standardisation x -> (x - mean) / std, fitted on the train split only."""

    mean: np.ndarray
    std: np.ndarray

    @classmethod
    def fit(cls, x: np.ndarray) -> "Scaler":
        x = np.asarray(x, dtype=np.float64)
        if x.shape[0] == 0:
            raise ValueError("cannot fit a scaler on zero rows")
        mean = x.mean(axis=0)
        std = x.std(axis=0)
        # A constant column (e.g. a fixed yaw) would divide by zero; leave it unscaled.
        std = np.where(std >= MIN_STD, std, 1.0)
        return cls(mean, std)

    def transform(self, x: np.ndarray) -> np.ndarray:
        return (np.asarray(x, dtype=np.float64) - self.mean) / self.std

    def inverse(self, z: np.ndarray) -> np.ndarray:
        return np.asarray(z, dtype=np.float64) * self.std + self.mean

    def as_dict(self) -> dict:
        return {"mean": np.atleast_1d(self.mean).tolist(), "std": np.atleast_1d(self.std).tolist()}


def predict_numpy_via_torch(net: nn.Module, x_scaled: np.ndarray) -> np.ndarray:
    """Forward pass of scaled features (N, F) -> scaled outputs (N,), in the net's dtype."""
    dtype = next(net.parameters()).dtype
    with torch.no_grad():
        return net(torch.as_tensor(x_scaled, dtype=dtype)).reshape(-1).double().numpy()

"""A hand-made MDE whose prediction can be worked out by hand, written as `pipe train` writes one
(safetensors weights, a meta.json with the weights' sha256).

The network (one hidden layer of three ReLUs) on the features of `planner.features`
(d0 = |ee - rod0|_xy, d1 = |ee - rod1|_xy, d2 = |rod0 - rod1|_xy, then the parameters):

    z0 = (d0 - 0.125) / 0.5,   z2 = (d2 - 0.25) / 0.125
    out = 0.5 relu(z0) + 0.25 relu(-z0) + 0.125 relu(z2) - 0.0625       (negative where every ReLU is 0)
    MDE = Y_MEAN + 0.2 out      with Y_MEAN = 0.0225
        = 0.01 + 0.2 (d0 - 0.125)+ + 0.1 (0.125 - d0)+ + 0.2 (d2 - 0.25)+        (metres)
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from planner.constants import DMAX, SCHEMA_VERSION, TASK_MODELS, TASK_SKILLS
from planner.digest import sha256_file
from planner.features import feature_names

Y_MEAN = 0.0225
Y_STD = 0.2
B_OUT = -0.0625  # output bias (exact in float32)
FLOOR = B_OUT * Y_STD + Y_MEAN  # the MDE where every ReLU is 0 (= 0.01), computed as the network does


def write_hand_mde(root: Path, skill: str, model: str, tasks: list[str], y_mean: float = Y_MEAN) -> Path:
    from safetensors.numpy import save_file

    names = list(feature_names(skill))
    n = len(names)
    w0 = np.zeros((3, n))
    w0[0, 0], w0[1, 0], w0[2, 2] = 1.0, -1.0, 1.0
    tensors = {"0.weight": w0.astype(np.float32), "0.bias": np.zeros(3, np.float32),
               "2.weight": np.array([[0.5, 0.25, 0.125]], np.float32), "2.bias": np.array([B_OUT], np.float32)}
    d = root / f"{skill}__{model}"
    d.mkdir(parents=True)
    save_file(tensors, str(d / "weights.safetensors"))
    sha = sha256_file(d / "weights.safetensors")
    x_mean, x_std = [0.0] * n, [1.0] * n
    x_mean[0], x_std[0], x_mean[2], x_std[2] = 0.125, 0.5, 0.25, 0.125
    meta = {"schema_version": SCHEMA_VERSION, "kind": "mde", "skill": skill, "model": model, "tasks": tasks,
            "feature_names": names,
            "scaler": {"features": {"mean": x_mean, "std": x_std}, "target": {"mean": [y_mean], "std": [Y_STD]}},
            "architecture": {"type": "mlp", "in_dim": n, "hidden": 3, "layers": 1, "activation": "relu"},
            "weights": {"best": "weights.safetensors", "sha256": {"weights.safetensors": sha}},
            "dmax": {t: DMAX[t].get(skill, 0.05) for t in tasks}}  # Table 5, as `pipe train --dmax paper` writes
    (d / "meta.json").write_text(json.dumps(meta))
    return d


def write_hand_mdes(root: Path, task: str) -> Path:
    """The hand MDE for every (skill, model) pair `task` plans with: a set the planner loads whole."""
    for skill in TASK_SKILLS[task]:
        for model in TASK_MODELS[task]:
            write_hand_mde(root, skill, model, [task])
    return root

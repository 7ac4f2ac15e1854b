"""Saving and loading trained MDEs: safetensors weights + a checked meta.json.

Weights are only ever written and read as safetensors (tensor-only), so loading
an MDE cannot execute code; anything else, e.g. a `torch.save` pickle, is refused
before it is parsed. The meta checks live in `planner.mde` so the planner and
this module apply the same rules.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import torch
from safetensors.torch import save

from pipeline.atomic import write_bytes
from pipeline.train.model import make_mlp
from planner.mde import LAST_FILE, META_FILE, WEIGHTS_FILE, MDELoadError, load_checked, load_tensors, read_meta, sha256_file

__all__ = [
    "CheckpointError", "LAST_FILE", "META_FILE", "WEIGHTS_FILE",
    "load_mlp", "load_weights", "read_meta", "save_weights", "write_meta",
]


class CheckpointError(MDELoadError):
    """A weights file is not a tensor-only safetensors file (or does not fit its meta)."""


def save_weights(path: str | os.PathLike, state_dict: dict[str, torch.Tensor]) -> str:
    """Write a state dict atomically as safetensors; returns the file's sha256."""
    tensors = {k: v.detach().to("cpu").contiguous() for k, v in state_dict.items()}
    data = save(tensors)
    path = Path(path)
    write_bytes(path, data)
    return sha256_file(path)


def load_weights(path: str | os.PathLike) -> dict[str, torch.Tensor]:
    """Tensors of a safetensors file; a pickle/zip/garbage file raises CheckpointError unread."""
    return {k: torch.from_numpy(v.copy()) for k, v in load_tensors(path, CheckpointError).items()}


def write_meta(mde_dir: str | os.PathLike, meta: dict) -> None:
    text = json.dumps(meta, indent=2) + "\n"
    write_bytes(Path(mde_dir) / META_FILE, text.encode())


def load_mlp(mde_dir: str | os.PathLike, which: str = "best") -> tuple[torch.nn.Module, dict]:
    """(network in eval mode, checked meta) of an MDE dir; `which` is `best` or `last`."""
    if which not in ("best", "last"):
        raise ValueError(f"which must be 'best' or 'last', got {which!r}")
    mde_dir = Path(mde_dir)
    name = WEIGHTS_FILE if which == "best" else LAST_FILE
    path = mde_dir / name
    meta, arrays = load_checked(mde_dir, name, CheckpointError)
    tensors = {k: torch.from_numpy(v.copy()) for k, v in arrays.items()}
    arch = meta["architecture"]
    net = make_mlp(int(arch["in_dim"]), int(arch["hidden"]), int(arch["layers"]))
    try:
        net.load_state_dict(tensors, strict=True)
    except RuntimeError as e:
        raise CheckpointError(f"{path} does not fit the architecture in {META_FILE}: {str(e).splitlines()[0]}; "
                              f"retrain with `pipe train`") from None
    return net.eval(), meta

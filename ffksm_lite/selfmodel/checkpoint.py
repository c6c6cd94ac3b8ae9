"""Checkpoint files: tensors and plain data only, written atomically, read without running code.

A checkpoint (``train``'s ``checkpoint.pt``, a shipped ``model.pt``) is a ``torch.save`` of a dict
of tensors, numbers, strings, lists and dicts. :func:`read_checkpoint` loads it with
``weights_only=True``: PyTorch's restricted unpickler rebuilds tensors and plain containers and
refuses every other object, so a crafted file cannot run code when the book opens it (a full
unpickle, ``weights_only=False``, would call whatever the file names). :func:`save_checkpoint`
checks the same rule before it writes, so that the book never writes a file it would refuse.
A checkpoint describes a whole :class:`~ffksm_lite.selfmodel.view.SelfModel` (weights, model config,
view geometry, renderer, the setup it was trained in): :func:`load_checkpoint` opens a training
run's ``checkpoint.pt`` (or its folder) or a shipped ``model.pt`` as one, without the trainer.
:func:`export_model` writes the weights alone (a shipped model), :func:`save_training_state`
everything a run needs to resume.

Explained in chapter 3 (``notebooks/03_self_model``), which writes the first checkpoints; the
shipped models of chapters 5 to 8 are read through it.
"""

from __future__ import annotations

import pickle
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ffksm_lite.files import atomic_write_json, atomic_write_with
from ffksm_lite.selfmodel.model import FFKSM, ModelConfig
from ffksm_lite.selfmodel.view import SelfModel, ViewGeometry

__all__ = [
    "CheckpointError",
    "save_checkpoint",
    "read_checkpoint",
    "plain",
    "load_checkpoint",
    "self_model_from_state",
    "export_model",
    "save_training_state",
    "CHECKPOINT_FORMAT",
]

_PLAIN = (str, int, float, bool, type(None))

#: the format of the checkpoints this book writes; a file of a later format is refused (one from
#: before formats were recorded reads as format 1)
CHECKPOINT_FORMAT = 1


class CheckpointError(ValueError):
    """A checkpoint file that the book refuses to load; the message names it and why."""

    def __init__(self, path, reason: str):
        self.path, self.reason = str(path), reason
        super().__init__(f"{path}: {reason}")


def plain(obj: Any, where: str = "checkpoint") -> Any:
    """``obj`` with numpy scalars turned into Python numbers; TypeError naming the key for anything
    that is not a tensor, a number, a string, None, or a list, tuple or dict of those."""
    if isinstance(obj, np.generic):  # before the plain types: np.float64 is a float subclass, pickled as numpy
        return obj.item()
    if isinstance(obj, torch.Tensor) or isinstance(obj, _PLAIN):
        return obj
    if isinstance(obj, dict):
        out = {}
        for k, v in obj.items():
            if not isinstance(k, (str, int)):
                raise TypeError(f"{where}: key {k!r} is a {type(k).__name__}, not a string or an int")
            out[k] = plain(v, f"{where}[{k!r}]")
        return out
    if isinstance(obj, (list, tuple)):
        return type(obj)(plain(v, f"{where}[{i}]") for i, v in enumerate(obj))
    raise TypeError(f"{where} is a {type(obj).__module__}.{type(obj).__name__}; a checkpoint holds only tensors and plain data")


def save_checkpoint(path: str | Path, state: dict) -> Path:
    """Write ``state`` (tensors and plain data, :func:`plain`) to ``path`` atomically, with its format."""
    state = plain({"format": CHECKPOINT_FORMAT, **state})
    return atomic_write_with(path, lambda f: torch.save(state, f))


def read_checkpoint(
    path: str | Path, device: str | torch.device = "cpu", required: Iterable[str] = ("model", "model_config")
) -> dict:
    """Load a checkpoint without running any code from it; :class:`CheckpointError` names the file
    and what is wrong (not a checkpoint, truncated, holding objects, missing entries)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such checkpoint")
    try:
        state = torch.load(path, map_location=device, weights_only=True)
    except pickle.UnpicklingError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise CheckpointError(
            path,
            "holds objects other than tensors and plain data, so it is refused (loading it "
            f"could run code); the book's own checkpoints never do ({first})",
        ) from exc
    except Exception as exc:  # a truncated zip, another file type: torch raises RuntimeError, EOFError, ...
        raise CheckpointError(
            path,
            f"not a readable checkpoint, perhaps truncated or not a torch file "
            f"({type(exc).__name__}: {str(exc).strip().splitlines()[0] if str(exc).strip() else ''})",
        ) from exc
    if not isinstance(state, dict):
        raise CheckpointError(path, f"holds a {type(state).__name__}, expected a dict of entries")
    if not isinstance(state.get("format", 1), int) or state.get("format", 1) > CHECKPOINT_FORMAT:
        raise CheckpointError(
            path, f"has format {state.get('format')!r}, and this book reads up to {CHECKPOINT_FORMAT}: a newer book wrote it"
        )
    missing = [k for k in required if k not in state]
    if missing:
        raise CheckpointError(
            path, f"lacks {', '.join(repr(k) for k in missing)} (entries: {', '.join(sorted(map(str, state)))})"
        )
    return state


def load_checkpoint(path: str | Path, device: str = "cpu") -> SelfModel:
    """A :class:`SelfModel` from a checkpoint written by :func:`train` (a file or its run folder),
    or from a shipped ``model.pt`` (:mod:`ffksm_lite.selfmodel.shipped`); no code from the file runs.
    :class:`CheckpointError` names the file and what is wrong with it."""
    path = Path(path)
    if path.is_dir():
        path = path / "checkpoint.pt"
    state = read_checkpoint(path, device, required=("model", "model_config", "geometry"))
    return self_model_from_state(state, path, device)


def self_model_from_state(state: dict, path: Path, device: str | torch.device = "cpu") -> SelfModel:
    """The :class:`SelfModel` a checkpoint's ``state`` describes (``path`` for the messages)."""
    if "renderer" in state:
        renderer = state["renderer"]
    elif isinstance(state.get("train_config"), dict) and "renderer" in state["train_config"]:
        renderer = state["train_config"]["renderer"]
    else:
        raise CheckpointError(path, "names no renderer (neither 'renderer' nor 'train_config.renderer')")
    try:
        model = FFKSM(ModelConfig.from_dict(state["model_config"]))
        model.load_state_dict(state["model"])
        geometry = ViewGeometry.from_dict(state["geometry"])
        sm = SelfModel(model, geometry, renderer, device)
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        raise CheckpointError(path, f"its model does not load ({type(exc).__name__}: {str(exc).splitlines()[0]})") from exc
    broken = [name for name, w in state["model"].items() if torch.is_tensor(w) and not torch.isfinite(w).all()]
    if broken:
        raise CheckpointError(path, f"its weights are not all finite ({', '.join(broken[:3])}): a diverged training wrote it")
    sm.trained_on = state.get("trained_on") or (
        {"robot": {"name": state["robot"]}} if isinstance(state.get("robot"), str) else None
    )
    sm.target = state.get("target") or (state.get("train_config") or {}).get("target")
    return sm


def export_model(sm: SelfModel, path: Path, extra: dict) -> Path:
    """Write a self-model's weights, model config, geometry and renderer (no optimiser) atomically to ``path``."""
    state = {
        "model": sm.model.state_dict(),
        "model_config": sm.model.config.to_dict(),
        "geometry": sm.geometry.to_dict(),
        "renderer": sm.renderer,
        **extra,
    }
    return save_checkpoint(path, state)


def save_training_state(
    run_dir: Path, sm: SelfModel, opt, step: int, restarts: int, history: list, train_config: dict, rng_state, extra: dict
) -> None:
    """A training run's ``checkpoint.pt`` (the model, the optimiser, the step, the random
    generators: everything a resumed run needs) and its ``metrics.json`` (the validation history)."""
    state = {
        "trained_on": sm.trained_on,
        "model": sm.model.state_dict(),
        "model_config": sm.model.config.to_dict(),
        "optimizer": opt.state_dict(),
        "step": step,
        "restarts": restarts,
        "history": history,
        "train_config": train_config,
        "geometry": sm.geometry.to_dict(),
        "rng": rng_state,
        **extra,
    }
    save_checkpoint(run_dir / "checkpoint.pt", state)
    atomic_write_json(run_dir / "metrics.json", {"step": step, "restarts": restarts, "history": history, **extra})

"""Training checkpoints without pickle: tensors in ``checkpoint.safetensors``, the rest in
``checkpoint.json``.

Tensors: ``model.<state key>`` (float32 as trained), ``optim.<param index>.<state key>`` (Adam's
step, exp_avg, exp_avg_sq). JSON: epoch and stage done, the optimiser's param_groups (lr,
betas, ...), the scheduler's state (ReduceLROnPlateau: best, num_bad_epochs, ...), the best
validation loss so far, and the SHA-256 of the tensor file. The tensor file is written first and
the JSON last (both atomically), so a run killed in between keeps the previous complete
checkpoint's JSON, whose hash then no longer matches: :func:`load_checkpoint` refuses it rather
than mixing two epochs.
"""

from __future__ import annotations

import math
from pathlib import Path

import torch
from safetensors.torch import load_file, save_file

from specdepth.errors import InputError
from specdepth.io.atomic import atomic_write
from specdepth.io.jsonfile import read_json, write_json
from specdepth.nets.card import sha256_file

CHECKPOINT_FORMAT = "specdepth.nets.checkpoint/1"
TENSORS, META = "checkpoint.safetensors", "checkpoint.json"


def _encode(value):
    """JSON-safe copy: tuples as lists, non-finite floats as strings ("inf", "-inf", "nan")."""
    if isinstance(value, dict):
        return {str(k): _encode(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_encode(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, torch.Tensor):
        return value.item()
    return value


def _decode(value):
    if isinstance(value, dict):
        return {k: _decode(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_decode(v) for v in value]
    if value in ("inf", "-inf", "nan"):
        return float(value)
    return value


def exists(run_dir: str | Path) -> bool:
    return (Path(run_dir) / META).is_file()


def save_checkpoint(run_dir: str | Path, model: torch.nn.Module, optimizer: torch.optim.Optimizer,
                    scheduler, info: dict) -> None:
    """Write the checkpoint of ``run_dir``; ``info`` (JSON-able: epoch, stage, best, ...) is stored
    as it is."""
    run_dir = Path(run_dir)
    tensors = {f"model.{k}": v.detach().to("cpu").contiguous().clone() for k, v in model.state_dict().items()}
    opt = optimizer.state_dict()
    plain_state: dict[str, dict] = {}
    for pid, state in opt["state"].items():
        for key, value in state.items():
            if isinstance(value, torch.Tensor):
                tensors[f"optim.{pid}.{key}"] = value.detach().to("cpu").contiguous().clone()
            else:
                plain_state.setdefault(str(pid), {})[key] = value
    with atomic_write(run_dir / TENSORS) as tmp:
        save_file(tensors, str(tmp), metadata={"format": CHECKPOINT_FORMAT})
    meta = {"format": CHECKPOINT_FORMAT, "tensors": TENSORS, "sha256": sha256_file(run_dir / TENSORS),
            "optimizer": {"param_groups": _encode(opt["param_groups"]), "plain_state": _encode(plain_state)},
            "scheduler": _encode(scheduler.state_dict()), **_encode(info)}
    write_json(run_dir / META, meta)


def load_checkpoint(run_dir: str | Path, model: torch.nn.Module, optimizer: torch.optim.Optimizer | None = None,
                    scheduler=None) -> dict:
    """Restore model, optimiser and scheduler from ``run_dir`` in place; returns the stored info
    (epoch, stage, best, ...). InputError for a missing, unfinished or mismatched checkpoint."""
    run_dir = Path(run_dir)
    meta = read_json(run_dir / META, "a specdepth training checkpoint (checkpoint.json)")
    if not isinstance(meta, dict) or meta.get("format") != CHECKPOINT_FORMAT:
        raise InputError(f"{run_dir / META}: not a specdepth training checkpoint ({CHECKPOINT_FORMAT})")
    tensors_path = run_dir / meta.get("tensors", TENSORS)
    if not tensors_path.is_file() or sha256_file(tensors_path) != meta.get("sha256"):
        raise InputError(f"{tensors_path}: missing or not the file {META} describes (a run stopped while saving?); "
                         "remove the run folder's checkpoint files to start again")
    tensors = load_file(str(tensors_path))
    state = {k[len("model."):]: v for k, v in tensors.items() if k.startswith("model.")}
    try:
        model.load_state_dict(state, strict=True)
    except RuntimeError as err:
        raise InputError(f"{tensors_path}: the checkpoint does not fit this network ({str(err).splitlines()[0]})") from None
    if optimizer is not None:
        groups = _decode(meta["optimizer"]["param_groups"])
        for group in groups:
            if "betas" in group:
                group["betas"] = tuple(group["betas"])
        state: dict[int, dict] = {}
        for key, value in tensors.items():
            if key.startswith("optim."):
                _, pid, name = key.split(".", 2)
                state.setdefault(int(pid), {})[name] = value
        for pid, values in _decode(meta["optimizer"].get("plain_state", {})).items():
            state.setdefault(int(pid), {}).update(values)
        optimizer.load_state_dict({"state": state, "param_groups": groups})
    if scheduler is not None:
        scheduler.load_state_dict(_decode(meta["scheduler"]))
    return {k: _decode(v) for k, v in meta.items() if k not in ("optimizer", "scheduler", "tensors", "sha256", "format")}

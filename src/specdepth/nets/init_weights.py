"""Start a new training run from the weights of an earlier network (``specdepth train ... --init W``).

The run is new (its own folder, seeds, data, schedule); only the starting weights come from
``W`` (a ``.safetensors`` with its model card, e.g. a shipped network), and with them the input
normalisation the network learned on (the card's ``input`` mean / std). The network the run
builds from its options must be the one of W's card: the task, the architecture, encoder,
decoder, heads and input layout (material: encoder, inputs, outputs). Config and model card
record ``"init": {"file", "sha256"}``.
"""

from __future__ import annotations

from pathlib import Path

from specdepth.errors import InputError

#: model card key -> the option that sets it, per kind of network.
MAP_FLAGS = {"task": "the task (specdepth train TASK)", "arch": "--arch", "encoder": "--encoder",
             "joint_decoder": "--joint-decoder", "decoder_channels": "the decoder_channels setting",
             "heads": "--heads", "in_channels": "--input-layout"}
MATERIAL_FLAGS = {"task": "the task (specdepth train TASK)", "encoder": "--encoder", "in_channels": "--inputs",
                  "outputs": "--outputs"}


def read_init(weights: str | Path) -> tuple[dict, dict]:
    """({"file", "sha256"}, model card) of the --init weights; InputError (one line) for a
    missing file or card, a hash mismatch or a file that is not .safetensors."""
    from specdepth.nets.card import read_card, verify_hash

    path = Path(weights)
    card = read_card(path)
    if path.suffix.lower() != ".safetensors":
        raise InputError(f"{path}: --init needs PyTorch weights, a <name>.safetensors file with its model card "
                         "(not the .onnx export)")
    return {"file": str(path), "sha256": verify_hash(path, card)}, card


def _normalised(spec: dict) -> dict:
    """The model card's network with the defaults of cards that leave them out."""
    spec = dict(spec)
    spec.setdefault("heads", [])
    spec.setdefault("in_channels", 3)
    spec["heads"] = list(spec["heads"])
    return spec


def _value(key: str, value, flag: str) -> str:
    """How the option ``flag`` of ``key`` spells the card's ``value``."""
    if key == "task":
        return f"train {value}"
    if key == "heads":
        return f"--heads {','.join(value)}" if value else "no --heads"
    if key == "in_channels":
        return {3: "--input-layout rgb", 5: "--input-layout rgbd"}.get(value, f"--inputs {value}")
    if key == "outputs":
        return f"--outputs {len(value)}"
    return f"{flag} {value}"


def check_init(weights: str | Path, card: dict, built: dict) -> None:
    """InputError (one line naming ``weights`` and each option to change) unless the network
    spec ``built`` (:func:`specdepth.nets.models.model_spec` of the run's model) is the one of
    ``card``."""
    have, want = _normalised(card.get("model") or {}), _normalised(built)
    flags = MATERIAL_FLAGS if want.get("task") == "material" else MAP_FLAGS
    if have.get("task") != want.get("task"):
        keys = ["task"]  # another task: nothing else compares
    else:
        keys = [k for k in flags if k != "task" and have.get(k) != want.get(k)
                and not (k == "joint_decoder" and want["task"] != "joint")]
    if not keys:
        return
    problems = [f"{flags[k]}: {want.get(k)} here, {have.get(k)} in its card (pass {_value(k, have.get(k), flags[k])})" for k in keys]
    raise InputError(f"{weights}: --init weights of another network: " + "; ".join(problems)
                     + "; or pass --init weights of the network these options build")


def load_init(model, init: dict) -> None:
    """Check ``model`` against the card of the weights ``init["file"]`` (:func:`check_init`; their
    SHA-256 must still be ``init["sha256"]``), then copy them (float16 on disk, as float32) into
    it, BatchNorm statistics included."""
    from specdepth.nets.models import load_weights, model_spec

    weights = init["file"]
    entry, card = read_init(weights)
    if init.get("sha256") and entry["sha256"] != init["sha256"]:
        raise InputError(f"{weights}: changed since the run was configured (SHA-256 {entry['sha256'][:12]}... is not "
                         f"{init['sha256'][:12]}...); start the run again")
    check_init(weights, card, model_spec(model))
    source, _ = load_weights(weights, "cpu")
    own = model.state_dict()
    model.load_state_dict({k: v.to(own[k].device, own[k].dtype) for k, v in source.state_dict().items()}, strict=True)

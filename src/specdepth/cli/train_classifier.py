"""``specdepth train-classifier``: the wrong-depth classifier of the learned removal, trained on a
network's heads over generator scenes the network did not learn on (needs the ``[train]`` extra;
the code is :mod:`specdepth.nets.wrong_depth`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from specdepth.cli.options import at_least


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train-classifier", help="train the learned removal's wrong-depth classifier (needs [train])",
                       description="Run the network on every scene of --data and --val, take pixels with raw depth "
                                   "(half on objects), and train the perceptron that says which raw depth is wrong "
                                   "(> 10 mm from the truth) from the network's heads and the raw depth's own cues; "
                                   "the epoch with the lowest validation loss is kept. Writes an ONNX graph beside "
                                   "the network (<network>.wrong-depth.onnx), which the pipeline then loads with it.")
    p.add_argument("--data", type=Path, required=True, metavar="DIR",
                   help="training scenes (specdepth generate --sensor), not the network's own training scenes")
    p.add_argument("--val", type=Path, required=True, metavar="DIR", help="validation scenes (the epoch is chosen on them)")
    p.add_argument("--network", type=Path, default=None, metavar="W",
                   help="the network whose heads the features read (default: the shipped joint network)")
    p.add_argument("-o", "--output", type=Path, default=None, metavar="OUT",
                   help="the .onnx file (default: beside the network, <network>.wrong-depth.onnx)")
    p.add_argument("--pixels-per-scene", type=int, default=6000, metavar="N", help="pixels drawn per scene (6000)")
    p.add_argument("--hidden", type=int, default=32, metavar="H", help="units of each of the two hidden layers (32)")
    p.add_argument("--epochs", type=int, default=12, metavar="E", help="epochs (12)")
    p.add_argument("--seed", type=int, default=0, help="seed of the pixel draws and the training (0)")
    p.add_argument("--threads", type=int, default=None, help="CPU threads for the network (default: all)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from specdepth.extras import require_extra

    require_extra("train", "specdepth train-classifier")
    from specdepth.cli.console import console, progress_bar
    from specdepth.nets.wrong_depth import WrongDepthTrainConfig, model_path, train
    from specdepth.pipeline import DEFAULT_WEIGHTS
    from specdepth.scene.dataset import sample_folders

    for name in ("pixels_per_scene", "hidden", "epochs"):
        at_least(getattr(args, name), 1, "--" + name.replace("_", "-"))
    network = args.network or DEFAULT_WEIGHTS
    output = args.output or model_path(network)
    scenes = sum(len(sample_folders(root, made_by="specdepth generate --sensor")) for root in (args.data, args.val))
    config = WrongDepthTrainConfig(data=str(args.data), val=str(args.val), output=str(output), network=str(network),
                                   pixels_per_scene=args.pixels_per_scene, hidden=args.hidden, epochs=args.epochs,
                                   seed=args.seed, threads=args.threads)
    with progress_bar(scenes, "running the network over the scenes") as advance:
        card = train(config, progress=advance)
    console.print(f"classifier: [bold]{output}[/bold]; epoch {card['epoch']} of {args.epochs}, validation AUC "
                  f"{card['val_auc']:.3f} (the reliability head alone: {card['val_auc_reliability_head']:.3f})")
    return 0

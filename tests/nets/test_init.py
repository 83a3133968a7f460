"""``specdepth train ... --init WEIGHTS``: a new run that starts from an earlier network's weights."""

import json
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("segmentation_models_pytorch")

from specdepth.errors import InputError  # noqa: E402
from specdepth.nets.config import TrainConfig  # noqa: E402

from .conftest import TINY_ENCODER, tiny_config  # noqa: E402


def _init(trained_run) -> dict:
    return {"file": trained_run["weights"]}


def test_init_starts_from_the_source_weights(trained_run, tiny_data, tmp_path):
    from torch.utils.data import DataLoader

    from specdepth.nets.card import sha256_file
    from specdepth.nets.data import SampleDataset
    from specdepth.nets.models import load_weights
    from specdepth.nets.samples import find_samples
    from specdepth.nets.map_task import validate
    from specdepth.nets.train import initial_model, resolve_config

    config = resolve_config(tiny_config(tiny_data, tmp_path / "run", seed=5, init=_init(trained_run)), resume=False)
    source, card = load_weights(trained_run["weights"])
    assert config.init == {"file": trained_run["weights"], "sha256": sha256_file(trained_run["weights"])}
    assert config.mean == card["input"]["mean"] and config.std == card["input"]["std"]  # not recomputed
    model = initial_model(config).eval()
    a, b = model.state_dict(), source.state_dict()
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    # step 0: the validation loss of the new run's network is the source's
    val = DataLoader(SampleDataset(find_samples(config.val, "joint"), task="joint", size=config.resolution,
                                   mean=config.mean, std=config.std), batch_size=4)
    cpu = torch.device("cpu")
    assert validate(model, val, config, cpu)[0] == validate(source, val, config, cpu)[0]


def test_init_run_records_it_and_resumes(trained_run, tiny_data, tmp_path):
    from specdepth.nets.train import train

    run_dir = tmp_path / "run"
    train(tiny_config(tiny_data, run_dir, epochs=1, seed=3, init=_init(trained_run)))
    config = TrainConfig.load(run_dir / "config.json")
    card = json.loads((run_dir / f"joint-unet-{TINY_ENCODER}.json").read_text())
    assert config.init["file"] == trained_run["weights"] and len(config.init["sha256"]) == 64
    assert card["init"] == config.init and config.seed == 3
    with pytest.raises(InputError, match="drop --init"):
        train(tiny_config(tiny_data, run_dir, epochs=2, init=_init(trained_run)), resume=True)
    result = train(tiny_config(tiny_data, run_dir, epochs=2), resume=True)
    assert result["last"]["epoch"] == 2 and TrainConfig.load(run_dir / "config.json").init == config.init


@pytest.mark.parametrize("overrides, flag", [
    ({"task": "normals"}, "pass train joint"),
    ({"encoder": "resnet18"}, f"pass --encoder {TINY_ENCODER}"),
    ({"heads": ["confidence"], "normal_loss": "aleatoric"}, "pass no --heads"),
    ({"joint_decoder": "separate"}, "pass --joint-decoder shared"),
])
def test_init_of_another_network_is_one_line_and_leaves_no_run(overrides, flag, trained_run, tiny_data, tmp_path):
    from specdepth.nets.train import train

    run_dir = tmp_path / "run"
    with pytest.raises(InputError, match=flag) as err:
        train(tiny_config(tiny_data, run_dir, init=_init(trained_run), **overrides))
    assert "\n" not in str(err.value) and trained_run["weights"] in str(err.value)
    assert not (run_dir / "config.json").exists()


def test_check_init_input_layout_and_material():
    from specdepth.nets.init_weights import check_init

    card = {"model": {"task": "joint", "arch": "unet", "encoder": "resnet18", "joint_decoder": "shared",
                      "decoder_channels": [256, 128, 64, 32, 16], "stride": 32, "outputs": ["normals", "boundary"]}}
    rgbd = dict(card["model"], heads=[], in_channels=5)
    with pytest.raises(InputError, match="pass --input-layout rgb"):
        check_init("w.safetensors", card, rgbd)
    check_init("w.safetensors", card, dict(card["model"], heads=[], in_channels=3))  # the defaults of older cards
    material = {"task": "material", "arch": "regression", "encoder": "resnet18", "in_channels": 6,
                "outputs": ["metallic", "roughness", "r", "g", "b"], "stride": 1}
    with pytest.raises(InputError, match="pass train joint"):
        check_init("w.safetensors", card, material)
    with pytest.raises(InputError, match="--inputs: 3 here, 6 in its card .pass --inputs 6.; --outputs"):
        check_init("m.safetensors", {"model": material}, dict(material, in_channels=3, outputs=["r", "g", "b", "x"]))


def test_init_cli_errors_exit_2(trained_run, tiny_data, tmp_path, capsys):
    from specdepth.cli.main import main

    base = ["train", "joint", "--data", str(tiny_data["train"]), "--encoder", TINY_ENCODER, "--resolution", "32",
            "--epochs", "1", "--batch", "4", "--workers", "0", "--threads", "1", "--no-progress"]
    for extra, message in ((["--init", trained_run["weights"], "--pretrained"], "give one"),
                           (["--init", str(tmp_path / "none.safetensors")], "file not found"),
                           (["--init", trained_run["weights"], "--encoder", "resnet18"], "--encoder")):
        assert main(base + extra + ["-o", str(tmp_path / "r")]) == 2
        err = capsys.readouterr().err.strip()
        assert message in err and len(err.splitlines()) == 1, err

"""The shared 40-class PointNet read into the project's own network: its names mapped explicitly,
every shape checked, anything else refused; its published accuracy reproduced on the test split."""
import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="the recognition tests need PyTorch (the recognition extra)")

from conftest import SHARED_DATA, shared_file  # noqa: E402
from sprintblur.recognition.pointnet import (PRETRAINED_NAMES, PRETRAINED_SHA256, PointNet,  # noqa: E402
                                             file_sha256, load_pretrained)

WEIGHTS = ("pretrained", "pointnet40", "pointnet40_state_dict.pt")


def test_the_mapping_covers_the_network_one_to_one():
    ours = PointNet().state_dict()
    assert sorted(PRETRAINED_NAMES.values()) == sorted(ours) and len(set(PRETRAINED_NAMES.values())) == len(ours)


def test_the_shared_file_loads_into_the_network():
    path = shared_file(*WEIGHTS)
    assert file_sha256(path) == PRETRAINED_SHA256
    model = load_pretrained(path)
    assert not model.training and model.n_classes == 40
    raw = torch.load(path, weights_only=True, map_location="cpu")
    ours = model.state_dict()
    for name, target in PRETRAINED_NAMES.items():
        assert torch.equal(ours[target], raw[name]), name
    # Eval mode is deterministic, and the batch does not change a cloud's logits.
    x = torch.rand(3, 1024, 3) - 0.5
    with torch.no_grad():
        a, b = model(x), model(x[1:2])
    torch.testing.assert_close(a[1:2], b, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("case", ["missing", "extra", "shape", "nan", "not a dict", "code"])
def test_what_is_not_the_network_is_refused_naming_the_file(tmp_path, case):
    raw = torch.load(shared_file(*WEIGHTS), weights_only=True, map_location="cpu")
    path = tmp_path / "weights.pt"
    if case == "missing":
        raw.pop("linear2.bias")
    elif case == "extra":
        raw["feature_model.conv6.weight"] = torch.zeros(1)
    elif case == "shape":
        raw["linear3.weight"] = raw["linear3.weight"][:, :128]
    elif case == "nan":
        raw["bn1.running_var"][0] = float("nan")
    elif case == "not a dict":
        raw = [1, 2, 3]
    if case == "code":
        class Payload:
            def __reduce__(self):
                return (print, ("ran",))
        torch.save({"a": Payload()}, path)
    else:
        torch.save(raw, path)
    with pytest.raises(ValueError) as e:
        load_pretrained(path)
    assert str(path) in str(e.value)


@pytest.mark.slow
def test_the_published_accuracy_on_the_test_split():
    from sprintblur.recognition import data

    shared_file(*WEIGHTS)
    root = SHARED_DATA / "modelnet40"
    if not root.is_dir():
        pytest.skip(f"the forty-class ModelNet is not at {root}")
    test = data.load_split(root, "test", classes=None, num_points=1024)
    assert len(test.labels) == 2468 and test.classes[24] == "person"
    model = load_pretrained(shared_file(*WEIGHTS))
    pts = torch.from_numpy(test.points)                                   # z up, as the project's clouds
    with torch.no_grad():
        pred = torch.cat([model(pts[i:i + 128]).argmax(1) for i in range(0, len(pts), 128)]).numpy()
    assert abs((pred == test.labels).mean() - 0.861) < 0.005               # 86.1 % published
    person = test.labels == 24
    assert (pred[person] == 24).sum() == 17 and (pred[~person] == 24).sum() == 2
    # The up axis matters: the columns fed as they are (z taken for y) give next to nothing.
    model.input_columns = (0, 1, 2)
    with torch.no_grad():
        wrong = torch.cat([model(pts[i:i + 128]).argmax(1) for i in range(0, len(pts), 128)]).numpy()
    assert (wrong == test.labels).mean() < 0.3


@pytest.mark.slow
def test_fine_tuning_from_the_shared_network_runs_and_resumes(tmp_path):
    from sprintblur.recognition.train import TrainConfig, train

    weights = str(shared_file(*WEIGHTS))
    root = SHARED_DATA / "modelnet40"
    if not root.is_dir():
        pytest.skip(f"the forty-class ModelNet is not at {root}")
    cfg = dict(data=str(root), out=str(tmp_path / "run"), arch="pointnet", init_from=weights, views="single",
               num_points=256, source_points=512, batch_size=16, lr=1e-4, per_class=3, max_steps_per_epoch=2,
               val_fraction=0.34, threads=1)
    first = train(TrainConfig(epochs=1, **cfg), log=lambda s: None)
    # Started from the trained network: full surfaces of held-out shapes are mostly right at once.
    assert first["history"][0]["val_full_acc"] > 0.6
    again = train(TrainConfig(epochs=2, **cfg), log=lambda s: None)
    assert again["epochs_done"] == 2 and again["history"][0] == first["history"][0]
    # Exported as an instrument's weights, it classifies z-up frames as the shared network does.
    from sprintblur.recognition.evaluate import load_model
    from sprintblur.recognition.instruments import classify
    from sprintblur.recognition.train import export_weights

    meta = export_weights(tmp_path / "run" / "best.pt", tmp_path / "w.pt")
    assert meta["arch"] == "pointnet" and meta["input_columns"] == [0, 2, 1]
    model, classes = load_model(tmp_path / "w.pt")
    assert model.input_columns == (0, 2, 1) and len(classes) == 40 and model.input_points == 256
    # The checkpoint itself, read as weights, keeps the column order too (it read z as y before:
    # 4 % on single views of the test split).
    model, _ = load_model(tmp_path / "run" / "best.pt")
    assert model.input_columns == (0, 2, 1)
    result = classify([np.random.default_rng(0).normal(0, 0.3, (500, 3))], weights=tmp_path / "w.pt", repeats=2)
    assert result.probs.shape == (1, 40) and abs(result.probs.sum() - 1.0) < 1e-5
    with pytest.raises(ValueError, match="needs arch='pointnet'"):
        TrainConfig(init_from=weights).validate()

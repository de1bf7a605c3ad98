"""Training the lidar40 instrument: forty classes from the data folder, single views, a
stratified validation split, resume."""
import json
import os
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="the recognition tests need PyTorch (the recognition extra)")

from sprintblur.recognition import data as rdata
from sprintblur.recognition.train import TrainConfig, export_weights, fixed_views, split_validation, train

REPO = Path(__file__).resolve().parents[2]
DATA40 = Path(os.environ.get("SPRINTBLUR_MODELNET40", REPO.parent / "shared" / "data" / "modelnet40"))
if not DATA40.is_dir():
    pytest.skip(f"the 40-class ModelNet data is not at {DATA40} (set SPRINTBLUR_MODELNET40)", allow_module_level=True)


def _cfg(out, **kw):
    base = dict(data=str(DATA40), out=str(out), classes=None, views="single", num_points=256, centers=(128, 32),
                per_class=3, val_fraction=0.34, batch_size=16, max_steps_per_epoch=5, epochs=4, lr=2e-3,
                schedule="cosine", balance=0.5, seed=0, threads=1)
    base.update(kw)
    return TrainConfig(**base)


def test_class_list_comes_from_the_data_folder():
    classes = rdata.list_classes(DATA40)
    assert len(classes) == 40 and classes == tuple(sorted(classes)) and "person" in classes
    assert rdata.list_classes(REPO.parent / "shared" / "data" / "modelnet40_5class") == rdata.CLASSES
    s = rdata.load_split(DATA40, "test", None, per_class=2)
    assert s.classes == classes and len(s.labels) == 80 and set(s.counts().values()) == {2}


def test_validation_split_is_stratified_fixed_and_disjoint():
    s = rdata.load_split(DATA40, "train", ("person", "lamp", "bowl", "chair"), per_class=50)
    tr, va = split_validation(s, 0.1, seed=0)
    tr2, va2 = split_validation(s, 0.1, seed=0)
    assert va.files == va2.files and tr.files == tr2.files
    assert not set(tr.files) & set(va.files) and len(tr.files) + len(va.files) == len(s.files)
    assert va.counts() == {"person": 5, "lamp": 5, "bowl": 5, "chair": 5}
    assert all(v > 0 for v in tr.counts().values())
    other = split_validation(s, 0.1, seed=1)[1]
    assert other.files != va.files
    v1, v2 = fixed_views(va, 256, 0), fixed_views(va, 256, 0)
    np.testing.assert_array_equal(v1.points, v2.points)
    assert v1.points.shape == (20, 256, 3)
    with pytest.raises(ValueError):
        split_validation(s, 0.0)


def test_config_refuses_bad_values(tmp_path):
    for bad in (dict(views="partial"), dict(schedule="linear"), dict(val_fraction=1.0), dict(balance=2.0),
                dict(centers=(32, 128)), dict(num_points=100), dict(per_class=-1)):
        with pytest.raises(ValueError):
            _cfg(tmp_path / "x", **bad).validate()


@pytest.mark.slow
def test_short_training_lowers_the_loss_on_forty_classes(tmp_path):
    res = train(_cfg(tmp_path / "run"), log=lambda s: None)
    h = res["history"]
    assert len(h) == 4 and res["best"]["epoch"] >= 1
    assert h[-1]["train_loss"] < h[0]["train_loss"] - 0.2, [e["train_loss"] for e in h]
    assert h[0]["train_loss"] < np.log(40) + 1.5
    assert all(e["selected_on"] == "val_single" and "val_full_acc" in e for e in h)
    assert not any(k.startswith("test") for k in h[0])   # the test split is not looked at
    meta = export_weights(tmp_path / "run" / "best.pt", tmp_path / "w.pt")
    assert meta["num_points"] == 256 and meta["centers"] == [128, 32] and len(meta["classes"]) == 40
    from sprintblur.recognition.evaluate import load_model
    model, classes = load_model(tmp_path / "w.pt")
    assert model.input_points == 256 and model(torch.rand(2, 256, 3)).shape == (2, 40)


@pytest.mark.slow
def test_resume_gives_the_same_result(tmp_path):
    kw = dict(per_class=2, val_fraction=0.5, max_steps_per_epoch=3, epochs=2, batch_size=8)
    a = train(_cfg(tmp_path / "a", **kw), log=lambda s: None)
    # The same run stopped after its first epoch, then started again on the same folder.
    first = train(_cfg(tmp_path / "b", stop_after_minutes=1e-9, **kw), log=lambda s: None)
    assert first["epochs_done"] == 1
    b = train(_cfg(tmp_path / "b", **kw), log=lambda s: None)
    assert b["epochs_done"] == 2
    for ea, eb in zip(a["history"], b["history"]):
        for k in ("train_loss", "val_single_loss", "val_full_loss", "lr"):
            assert ea[k] == eb[k], k
    wa = torch.load(tmp_path / "a" / "last.pt", weights_only=True)["model"]
    wb = torch.load(tmp_path / "b" / "last.pt", weights_only=True)["model"]
    for k in wa:
        torch.testing.assert_close(wa[k], wb[k], rtol=0, atol=0)
    log = [json.loads(x) for x in (tmp_path / "b" / "log.jsonl").read_text().splitlines()]
    assert [e["epoch"] for e in log] == [1, 2]

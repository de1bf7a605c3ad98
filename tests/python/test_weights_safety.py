"""Weights and checkpoints are read with weights_only=True: a pickle payload is refused and runs
nothing, and a file that is not a model is refused with a ValueError (exit 2 on the CLI)."""
from __future__ import annotations

import builtins
import dataclasses
import io
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="the recognition tests need PyTorch (the recognition extra)")

from sprintblur.cli import main
from sprintblur.recognition import evaluate as ev
from sprintblur.recognition.checkpoint import atomic_save, plain, safe_load
from sprintblur.recognition.model import PointNet2SSG
from sprintblur.recognition.train import TrainConfig, export_weights, train

REPO = Path(__file__).resolve().parents[2]
DATA = Path(os.environ.get("SPRINTBLUR_MODELNET", REPO.parent / "shared" / "data" / "modelnet40_5class"))


class _Payload:
    """Unpickling this calls open(marker, "w"): the file appears if the pickle is run."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return builtins.open, (self.marker, "w")


def _evil(path, marker, where="model"):
    small = {"w": torch.zeros(2)}
    ck = {"model": small, "classes": ["person", "car"]}
    ck[where] = _Payload(marker)
    torch.save(ck, path)
    return path


def test_the_payload_is_real(tmp_path):
    # The same file, loaded the unsafe way, does create the marker: the refusals below mean something.
    marker = tmp_path / "ran"
    torch.load(_evil(tmp_path / "evil.pt", marker), weights_only=False)
    assert marker.exists()


@pytest.mark.slow
def test_payload_refused_by_load_model_resume_and_export(tmp_path):
    marker = tmp_path / "ran"
    evil = _evil(tmp_path / "evil.pt", marker)
    with pytest.raises(ValueError, match="refused.*could run code"):
        ev.load_model(evil)
    with pytest.raises(ValueError, match="refused"):
        export_weights(evil, tmp_path / "out.pt")
    assert not (tmp_path / "out.pt").exists()
    run = tmp_path / "run"
    run.mkdir()
    _evil(run / "last.pt", marker, where="optimizer")
    cfg = TrainConfig(data=str(DATA), out=str(run), epochs=1, max_steps_per_epoch=1, batch_size=4,
                      classes=("person", "bottle"))
    with pytest.raises(ValueError, match="refused"):
        train(cfg, log=lambda s: None)
    assert not marker.exists()


def test_payload_refused_through_the_cli(tmp_path):
    marker = tmp_path / "ran"
    evil = _evil(tmp_path / "evil.pt", marker)
    r = subprocess.run([sys.executable, "-m", "sprintblur", "evaluate", "--weights", str(evil)],
                       capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    err = r.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("sprintblur evaluate: error:") and "refused" in err[0]
    assert not marker.exists()
    assert r.stdout == ""   # refused before anything was evaluated


def _not_models(tmp_path):
    rng = np.random.default_rng(0)
    files = {}
    files["random bytes"] = tmp_path / "random.pt"
    files["random bytes"].write_bytes(rng.integers(0, 256, 4096, dtype=np.uint8).tobytes())
    files["empty"] = tmp_path / "empty.pt"
    files["empty"].write_bytes(b"")
    files["zip of something else"] = tmp_path / "other.pt"
    with zipfile.ZipFile(files["zip of something else"], "w") as z:
        z.writestr("archive/notes.txt", "hello")
        z.writestr("readme.md", "not a model")
    files["a tensor, not a dict"] = tmp_path / "tensor.pt"
    torch.save(torch.zeros(3), files["a tensor, not a dict"])
    files["no model entry"] = tmp_path / "nomodel.pt"
    torch.save({"weights": {}}, files["no model entry"])
    files["wrong shapes"] = tmp_path / "shapes.pt"
    sd = PointNet2SSG(num_classes=5).state_dict()
    sd = {k: torch.zeros(tuple(s + 1 for s in v.shape)) if v.ndim else v for k, v in sd.items()}
    torch.save({"model": sd, "classes": ["airplane", "bottle", "car", "person", "table"]}, files["wrong shapes"])
    files["classes do not fit"] = tmp_path / "classes.pt"
    torch.save({"model": PointNet2SSG(num_classes=5).state_dict(), "classes": ["a", "b"]},
               files["classes do not fit"])
    files["classes not names"] = tmp_path / "classnames.pt"
    torch.save({"model": PointNet2SSG(num_classes=2).state_dict(), "classes": [1, 2]}, files["classes not names"])
    files["numpy inside"] = tmp_path / "numpy.pt"
    torch.save({"model": {"w": torch.zeros(1)}, "stats": np.zeros(3)}, files["numpy inside"])
    return files


def test_files_that_are_not_models_are_refused(tmp_path, capsys):
    for what, path in _not_models(tmp_path).items():
        with pytest.raises(ValueError, match=str(path.name)):
            ev.load_model(path)
        assert main(["evaluate", "--weights", str(path)]) == 2, what
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("sprintblur evaluate: error:"), (what, err)
    assert main(["evaluate", "--weights", str(tmp_path / "missing.pt")]) == 2
    assert "no such file" in capsys.readouterr().err
    assert main(["evaluate", "--weights", str(tmp_path)]) == 2
    assert "folder" in capsys.readouterr().err
    with pytest.raises(ValueError, match="numpy"):
        safe_load(tmp_path / "numpy.pt")


def test_shipped_weights_load_without_code():
    ck = torch.load(ev.WEIGHTS, map_location="cpu", weights_only=True)
    model, classes = ev.load_model()
    assert list(classes) == ck["classes"]
    for k, v in model.state_dict().items():
        assert torch.equal(v, ck["model"][k]), k


def test_plain_makes_checkpoints_loadable_with_weights_only(tmp_path):
    @dataclasses.dataclass
    class Stats:
        mean: float
        values: tuple

    obj = {"arr": np.arange(4.0), "n": np.int64(3), "x": np.float32(0.5), "cfg": Stats(1.0, (1, 2)),
           "rng": np.random.default_rng(5).bit_generator.state, "path": tmp_path, "t": torch.ones(2)}
    atomic_save(plain(obj), tmp_path / "c.pt")
    back = safe_load(tmp_path / "c.pt")
    assert torch.equal(back["arr"], torch.arange(4.0, dtype=torch.float64))
    assert back["n"] == 3 and isinstance(back["n"], int) and back["x"] == 0.5
    assert back["cfg"] == {"mean": 1.0, "values": (1, 2)} and back["path"] == str(tmp_path)
    # A numpy RNG state survives as plain data and restores the same stream.
    g = np.random.default_rng(5)
    g.bit_generator.state = back["rng"]
    assert g.random() == np.random.default_rng(5).random()
    with pytest.raises(TypeError, match="cannot store"):
        plain({"f": lambda: 0})
    buf = io.BytesIO()
    torch.save(plain(obj), buf)
    buf.seek(0)
    torch.load(buf, weights_only=True)


@pytest.mark.slow
def test_resume_continues_exactly_as_an_uninterrupted_run(tmp_path):
    kw = dict(data=str(DATA), max_steps_per_epoch=2, seed=3, batch_size=8, classes=("person", "bottle"))
    straight = train(TrainConfig(out=str(tmp_path / "a"), epochs=2, **kw), log=lambda s: None)
    train(TrainConfig(out=str(tmp_path / "b"), epochs=1, **kw), log=lambda s: None)
    logs = []
    resumed = train(TrainConfig(out=str(tmp_path / "b"), epochs=2, **kw), log=logs.append)
    assert any("resumed" in s for s in logs)
    a = safe_load(tmp_path / "a" / "last.pt")
    b = safe_load(tmp_path / "b" / "last.pt")
    for k in a["model"]:
        assert torch.equal(a["model"][k], b["model"][k]), k
    assert torch.equal(a["torch_rng"], b["torch_rng"])
    assert [h["train_loss"] for h in straight["history"]] == [h["train_loss"] for h in resumed["history"]]

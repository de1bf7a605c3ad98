"""Recognition: loader, grouping kernels, model, training, evaluation and tables."""
from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="the recognition tests need PyTorch (the recognition extra)")

from sprintblur import _core
from sprintblur.recognition import data as rdata
from sprintblur.recognition import evaluate as ev
from sprintblur.recognition import grouping, tables
from sprintblur.recognition.fused import BNReLUMax
from sprintblur.recognition.model import CLASSES, PointNet2SSG, count_parameters
from sprintblur.recognition.train import TrainConfig, atomic_save, train

REPO = Path(__file__).resolve().parents[2]
DATA = Path(os.environ.get("SPRINTBLUR_MODELNET", REPO.parent / "shared" / "data" / "modelnet40_5class"))


def _data() -> Path:
    """The five-class ModelNet folder; the test is skipped where it is absent."""
    if not DATA.is_dir():
        pytest.skip(f"the ModelNet data is not at {DATA} (set SPRINTBLUR_MODELNET)")
    return DATA
COUNTS = {"train": {"person": 88, "car": 197, "airplane": 626, "bottle": 335, "table": 392},
          "test": {"person": 20, "car": 100, "airplane": 100, "bottle": 100, "table": 100}}


@pytest.fixture(scope="module")
def test_split(modelnet5_test):
    return modelnet5_test


# --- loader ------------------------------------------------------------------------------------

@pytest.mark.parametrize("split", ["train", "test"])
def test_loader_counts_per_class_and_split(split):
    s = rdata.load_split(_data(), split)
    assert s.counts() == COUNTS[split]
    assert s.points.shape == (sum(COUNTS[split].values()), 1024, 3) and s.points.dtype == np.float32
    r = np.linalg.norm(s.points - s.points.mean(axis=1, keepdims=True), axis=2).max(axis=1)
    np.testing.assert_allclose(r, 1.0, atol=1e-5)


def test_loader_takes_the_path_from_the_environment(monkeypatch):
    monkeypatch.setenv(rdata.ENV_VAR, str(_data()))
    assert len(rdata.list_files(None, "test")) == 420
    monkeypatch.delenv(rdata.ENV_VAR)
    with pytest.raises(ValueError, match="SPRINTBLUR_MODELNET"):
        rdata.data_root(None)


def _write_cube_off(path: Path, glued_header: bool):
    v = [(x, y, z) for x in (0, 2) for y in (0, 2) for z in (0, 2)]
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    head = "OFF8 6 0\n" if glued_header else "OFF\n# a comment\n8 6 0\n"
    body = "".join(f"{a} {b} {c}\n" for a, b, c in v) + "".join("4 " + " ".join(map(str, q)) + "\n" for q in quads)
    path.write_text(head + body)


def test_loader_reads_off_meshes_and_txt_points(tmp_path):
    for cls in CLASSES:
        for split in ("train", "test"):
            (tmp_path / cls / split).mkdir(parents=True)
    _write_cube_off(tmp_path / "person" / "test" / "person_0001.off", glued_header=True)
    _write_cube_off(tmp_path / "car" / "test" / "car_0001.off", glued_header=False)
    rng = np.random.default_rng(1)
    pts = rng.normal(size=(3000, 6))
    np.savetxt(tmp_path / "table" / "test" / "table_0001.txt", pts, delimiter=",", fmt="%.6f")
    np.savetxt(tmp_path / "bottle" / "test" / "bottle_0001.txt", pts[:500], fmt="%.6f")
    np.save(tmp_path / "airplane" / "test" / "airplane_0001.npy", pts[:1024, :3].astype(np.float32))
    s = rdata.load_split(tmp_path, "test")
    assert s.counts() == {c: 1 for c in CLASSES}
    assert s.points.shape == (5, 1024, 3)
    cube = s.points[list(s.labels).index(CLASSES.index("person"))]
    # Surface samples of a cube (shifted and scaled by the normalisation): every point lies on
    # a face, i.e. has one coordinate at that axis's minimum or maximum.
    lo, hi = cube.min(axis=0), cube.max(axis=0)
    on_face = np.concatenate([np.isclose(cube, lo, atol=1e-5), np.isclose(cube, hi, atol=1e-5)], axis=1)
    assert on_face.any(axis=1).all()
    # Area weighting: each of the six equal faces gets about a sixth of the points.
    assert np.all(np.abs(on_face.sum(axis=0) / 1024 - 1 / 6) < 0.05)
    np.testing.assert_allclose(np.linalg.norm(s.points, axis=2).max(axis=1), 1.0, atol=1e-5)
    # The same file gives the same cloud every time.
    np.testing.assert_array_equal(rdata.load_points(tmp_path / "person" / "test" / "person_0001.off"), cube)


def test_loader_rejects_bad_input(tmp_path):
    with pytest.raises(ValueError, match="not a directory"):
        rdata.load_split(tmp_path / "nope", "test")
    with pytest.raises(ValueError, match="missing"):
        rdata.load_split(tmp_path, "test")
    with pytest.raises(ValueError, match="split"):
        rdata.load_split(_data(), "validation")
    bad = tmp_path / "bad.off"
    bad.write_text("PLY\n")
    with pytest.raises(ValueError, match="OFF"):
        rdata.load_points(bad)
    bad.write_text("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n")
    with pytest.raises(ValueError, match="bad face"):
        rdata.load_points(bad)
    np.save(tmp_path / "nan.npy", np.full((10, 3), np.nan))
    with pytest.raises(ValueError, match="NaN"):
        rdata.load_points(tmp_path / "nan.npy")


def test_augmentation_keeps_shape_and_stays_in_range():
    rng = np.random.default_rng(0)
    x = rdata.load_split(_data(), "test").points[:8]
    y = rdata.augment(x, rng)
    assert y.shape == x.shape and not np.shares_memory(x, y)
    assert np.abs(y).max() <= 1.25 + 0.1 + 1e-5


# --- grouping kernels --------------------------------------------------------------------------

def fps_numpy(x, m, start):
    best = np.full(len(x), np.inf, dtype=np.float32)
    out, cur = [], start
    for _ in range(m):
        out.append(cur)
        d = x - x[cur]
        best = np.minimum(best, d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2])
        cur = int(np.argmax(best))
    return np.array(out)


def ball_numpy(x, c, r, k):
    out = np.empty((len(c), k), dtype=np.int64)
    for j, cc in enumerate(c):
        d = x - cc
        inside = np.flatnonzero(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2] <= np.float32(r * r))
        if len(inside) == 0:
            inside = [int(np.argmin((d.astype(np.float64) ** 2).sum(1)))]
        row = list(inside[:k])
        out[j] = row + [row[0]] * (k - len(row))
    return out


def test_cpp_fps_and_ball_query_equal_numpy_reference():
    rng = np.random.default_rng(3)
    x = rng.uniform(-1, 1, (4, 700, 3)).astype(np.float32)
    start = np.array([0, 5, 699, 321])
    idx = _core.farthest_point_sample(x, 128, start)
    for b in range(4):
        np.testing.assert_array_equal(idx[b], fps_numpy(x[b], 128, start[b]))
        assert len(set(idx[b].tolist())) == 128
    centres = np.take_along_axis(x, idx[..., None], 1)
    centres[0, :5] += 5.0  # far away: empty balls take the nearest point
    g = _core.ball_query(x, centres, 0.2, 32)
    for b in range(4):
        np.testing.assert_array_equal(g[b], ball_numpy(x[b], centres[b], 0.2, 32))
    # The torch front ends and the pure-PyTorch references agree with the kernels.
    t = torch.from_numpy(x)
    assert torch.equal(grouping.farthest_point_sample(t, 128, torch.from_numpy(start)),
                       grouping.farthest_point_sample_torch(t, 128, torch.from_numpy(start)))
    assert torch.equal(grouping.ball_query(t, torch.from_numpy(centres), 0.2, 32),
                       grouping.ball_query_torch(t, torch.from_numpy(centres), 0.2, 32))
    # One thread or many: the same answer.
    np.testing.assert_array_equal(_core.farthest_point_sample(x, 64, None, 1), _core.farthest_point_sample(x, 64, None, 4))


def test_grouping_kernels_reject_bad_input():
    x = np.zeros((2, 10, 3), np.float32)
    with pytest.raises(ValueError, match="exceeds"):
        _core.farthest_point_sample(x, 11)
    with pytest.raises(ValueError, match="shape"):
        _core.farthest_point_sample(np.zeros((10, 3), np.float32), 2)
    with pytest.raises(ValueError, match="start"):
        _core.farthest_point_sample(x, 2, np.array([0, 10]))
    with pytest.raises(ValueError, match="radius"):
        _core.ball_query(x, x[:, :2], -1.0, 4)
    with pytest.raises(ValueError, match="batch"):
        _core.ball_query(x, x[:1], 0.1, 4)
    bad = x.copy()
    bad[1, 3, 2] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        _core.ball_query(bad, x, 0.1, 4)
    with pytest.raises(ValueError, match="outside"):
        _core.gather_rows(x, np.array([[0, 10], [0, 1]]))
    np.testing.assert_array_equal(_core.gather_rows(np.arange(12, dtype=np.float32).reshape(2, 2, 3),
                                                    np.array([[1], [0]])), [[[3, 4, 5]], [[6, 7, 8]]])


# --- model -------------------------------------------------------------------------------------

def test_fused_norm_relu_max_equals_the_plain_layers():
    torch.manual_seed(0)
    g, k, c = 6, 5, 8
    fused = BNReLUMax(c).double()
    with torch.no_grad():
        fused.bn.weight.copy_(torch.randn(c))  # some negative scales: the min branch
        fused.bn.bias.copy_(torch.randn(c))
    ref = torch.nn.BatchNorm1d(c).double()
    ref.load_state_dict(fused.bn.state_dict())
    for training in (True, False):
        fused.train(training)
        ref.train(training)
        y1 = torch.randn(g * k, c, dtype=torch.double, requires_grad=True)
        y2 = y1.detach().clone().requires_grad_()
        o1 = fused(y1, g)
        o2 = torch.relu(ref(y2)).view(g, k, c).amax(1)
        w = torch.randn(g, c, dtype=torch.double)
        (o1 * w).sum().backward()
        (o2 * w).sum().backward()
        torch.testing.assert_close(o1, o2)
        torch.testing.assert_close(y1.grad, y2.grad)
        torch.testing.assert_close(fused.bn.weight.grad, ref.weight.grad)
        torch.testing.assert_close(fused.bn.bias.grad, ref.bias.grad)
        torch.testing.assert_close(fused.bn.running_var, ref.running_var)
        fused.bn.weight.grad = fused.bn.bias.grad = ref.weight.grad = ref.bias.grad = None


def test_forward_shapes_and_parameter_count():
    torch.manual_seed(0)
    m = PointNet2SSG()
    assert 1.4e6 < count_parameters(m) < 1.6e6
    x = torch.rand(3, 1024, 3)
    xyz1, f1 = m.sa1(x, None)
    assert xyz1.shape == (3, 512, 3) and f1.shape == (3, 512, 128)
    xyz2, f2 = m.sa2(xyz1, f1)
    assert xyz2.shape == (3, 128, 3) and f2.shape == (3, 128, 256)
    assert m(x).shape == (3, 5)
    m.eval()
    assert m(x[:1]).shape == (1, 5)
    with pytest.raises(ValueError, match="shape"):
        m(torch.rand(2, 1024, 4))
    with pytest.raises(ValueError, match="512"):
        m(torch.rand(2, 100, 3))


@pytest.mark.slow
def test_short_training_run_lowers_the_loss(test_split):
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    pick = np.concatenate([np.flatnonzero(test_split.labels == i)[:3] for i in range(5)])
    x = torch.from_numpy(test_split.points[pick])
    y = torch.from_numpy(test_split.labels[pick])
    m = PointNet2SSG()
    opt = torch.optim.Adam(m.parameters(), lr=1e-3, weight_decay=1e-4)
    losses = []
    for _ in range(7):
        opt.zero_grad()
        loss = torch.nn.functional.cross_entropy(m(torch.from_numpy(rdata.augment(x.numpy(), rng))), y)
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert np.mean(losses[-3:]) < 0.7 * np.mean(losses[:2]), losses


@pytest.mark.slow
def test_training_checkpoints_and_resumes(tmp_path):
    # Two classes keep the per-epoch test pass short.
    cfg = TrainConfig(data=str(_data()), out=str(tmp_path / "run"), epochs=1, max_steps_per_epoch=2, seed=1,
                      batch_size=8, classes=("person", "bottle"))
    r1 = train(cfg, log=lambda s: None)
    assert r1["epochs_done"] == 1 and (tmp_path / "run" / "last.pt").exists() and (tmp_path / "run" / "best.pt").exists()
    cfg.epochs = 2
    logs = []
    r2 = train(cfg, log=logs.append)
    assert any("resumed" in s for s in logs)
    assert [h["epoch"] for h in r2["history"]] == [1, 2]
    lines = [json.loads(s) for s in (tmp_path / "run" / "log.jsonl").read_text().splitlines()]
    assert [e["epoch"] for e in lines] == [1, 2]
    assert {"train_loss", "train_acc", "test_acc", "test_per_class", "seconds_per_step"} <= set(lines[0])
    assert sorted(os.listdir(tmp_path / "run")) == ["best.pt", "last.pt", "log.jsonl"]   # no temporary files
    # Both checkpoints export to inference weights that load and classify two classes.
    from sprintblur.recognition.train import export_weights

    for which in ("best", "last"):
        meta = export_weights(tmp_path / "run" / f"{which}.pt", tmp_path / f"{which}_w.pt")
        assert meta["classes"] == ["person", "bottle"] and meta["epoch"] in (1, 2)
        model, classes = ev.load_model(tmp_path / f"{which}_w.pt")
        assert classes == ("person", "bottle") and model(torch.rand(2, 1024, 3)).shape == (2, 2)
    assert export_weights(tmp_path / "run" / "last.pt", tmp_path / "l.pt")["epoch"] == 2
    with pytest.raises(ValueError, match="batch_size"):
        train(TrainConfig(data=str(_data()), out=str(tmp_path / "x"), batch_size=1))


def test_atomic_save_leaves_the_old_file_on_failure(tmp_path):
    p = tmp_path / "ck.pt"
    atomic_save({"a": 1}, p)

    class Unpicklable:
        def __reduce__(self):
            raise RuntimeError("no")

    with pytest.raises(RuntimeError):
        atomic_save({"a": Unpicklable()}, p)
    assert torch.load(p, weights_only=False) == {"a": 1}
    assert [q.name for q in tmp_path.iterdir()] == ["ck.pt"]


# --- shipped weights and evaluation ------------------------------------------------------------

@pytest.mark.slow
def test_shipped_weights_reach_93_percent_on_the_test_split(test_split):
    model, classes = ev.load_model()
    assert classes == CLASSES
    from sprintblur.recognition.train import evaluate_shapes

    rep = evaluate_shapes(model, test_split)
    assert rep["n"] == 420
    assert rep["overall"] >= 0.93, rep
    assert rep["per_class"]["person"] >= 0.8, rep


def test_up_rotation_is_proper_and_maps_the_axis_to_z():
    for up, v in {"x": [1, 0, 0], "-x": [-1, 0, 0], "y": [0, 1, 0], "-y": [0, -1, 0], "z": [0, 0, 1],
                  "-z": [0, 0, -1]}.items():
        r = ev.up_rotation(up)
        np.testing.assert_allclose(r @ np.array(v, float), [0, 0, 1])
        assert np.isclose(np.linalg.det(r), 1.0)
    with pytest.raises(ValueError, match="up"):
        ev.up_rotation("w")


def test_prepare_frame_samples_pads_and_normalises():
    rng = np.random.default_rng(0)
    big = rng.normal(size=(3000, 3)) * 5 + 100
    small = rng.normal(size=(40, 3))
    for f in (big, small):
        p = ev.prepare_frame(f, rng=np.random.default_rng(1))
        assert p.shape == (1024, 3) and p.dtype == np.float32
        assert np.isclose(np.linalg.norm(p, axis=1).max(), 1.0, atol=1e-5)
    # Padding keeps every original point.
    p = ev.prepare_frame(small, rng=np.random.default_rng(1))
    assert len(np.unique(p, axis=0)) == 40
    with pytest.raises(ValueError, match="no points"):
        ev.prepare_frame(np.zeros((0, 3)))
    with pytest.raises(ValueError, match="shape"):
        ev.prepare_frame(np.zeros((5, 2)))


@pytest.fixture(scope="module")
def frames_result(test_split):
    # Persons and airplanes of the test split as "frames" of two methods, thinned to
    # different sizes like LiDAR frames; a person frame is rotated to y-up to check `up`.
    model, classes = ev.load_model()
    persons = test_split.points[test_split.labels == CLASSES.index("person")][:8]
    planes = test_split.points[test_split.labels == CLASSES.index("airplane")][:8]
    rng = np.random.default_rng(5)
    frames = {"persons": [p[rng.choice(1024, 300 + 60 * i, replace=False)] * 1.8 + [10, 2, 0]
                          for i, p in enumerate(persons)],
              "airplanes": [p for p in planes],
              "persons_y_up": [p[:, [1, 2, 0]] for p in persons]}
    res = ev.evaluate_methods(frames, model, classes, repeats=3, seed=0,
                              seconds_per_frame={"persons": 0.5}, metrics={"persons": {"chamfer_visible": 0.01}})
    return frames, res, model, classes


def test_evaluate_methods_accuracy_and_halves(frames_result):
    frames, res, model, classes = frames_result
    rows = {r["method"]: r for r in res.summary()}
    assert rows["persons"]["acc_all_mean"] >= 75.0
    assert rows["airplanes"]["acc_all_mean"] == 0.0
    assert res.methods["persons"].predictions.shape == (3, 8)
    assert rows["persons"]["points_first_mean"] == np.mean([300 + 60 * i for i in range(4)])
    assert rows["persons"]["points_second_mean"] == np.mean([300 + 60 * i for i in range(4, 8)])
    assert rows["persons"]["seconds_per_frame"] == 0.5 and rows["persons"]["chamfer_visible"] == 0.01
    # A y-up copy is recognised once its vertical axis is named.
    upright = ev.evaluate_methods({"p": frames["persons_y_up"]}, model, classes, repeats=1, up="y")
    assert upright.summary()[0]["acc_all_mean"] >= 75.0


def test_evaluation_is_deterministic_for_a_seed(frames_result):
    frames, res, model, classes = frames_result
    again = ev.evaluate_methods({"persons": frames["persons"]}, model, classes, repeats=3, seed=0)
    np.testing.assert_array_equal(again.methods["persons"].predictions, res.methods["persons"].predictions)
    np.testing.assert_array_equal(again.methods["persons"].person_prob, res.methods["persons"].person_prob)
    other = ev.evaluate_methods({"persons": frames["persons"]}, model, classes, repeats=3, seed=7)
    assert not np.array_equal(other.methods["persons"].person_prob, res.methods["persons"].person_prob)


def test_evaluate_methods_rejects_bad_input(frames_result):
    frames, _, model, classes = frames_result
    with pytest.raises(ValueError, match="same number"):
        ev.evaluate_methods({"a": frames["persons"], "b": frames["persons"][:3]}, model, classes)
    with pytest.raises(ValueError, match="empty"):
        ev.evaluate_methods({}, model, classes)
    with pytest.raises(ValueError, match="shape"):
        ev.evaluate_methods({"a": [np.zeros((10, 2))]}, model, classes)
    with pytest.raises(ValueError, match="metrics"):
        ev.evaluate_methods({"a": frames["persons"]}, model, classes, metrics={"b": {}})
    # An empty frame is allowed and counts as not recognised.
    r = ev.evaluate_methods({"a": [frames["persons"][0], np.zeros((0, 3))]}, model, classes, repeats=1)
    assert r.methods["a"].predictions[0, 1] == -1


def test_tables_have_our_and_the_papers_figures(frames_result, tmp_path):
    frames, _, model, classes = frames_result
    named = {"none": frames["airplanes"], "proposed": frames["persons"]}
    res = ev.evaluate_methods(named, model, classes, repeats=2, seconds_per_frame={"none": 0.0, "proposed": 0.1})
    paths = tables.write_tables(res, tmp_path)
    assert sorted(p.name for p in paths) == ["recognition_table1.csv", "recognition_table2.csv",
                                             "recognition_table3.csv", "recognition_tables.md"]
    t1 = list(csv.DictReader(open(tmp_path / "recognition_table1.csv")))
    assert [r["method"] for r in t1] == ["none", "proposed"]
    assert float(t1[0]["paper_accuracy"]) == 37.0 and float(t1[1]["paper_accuracy"]) == 69.6
    t2 = list(csv.DictReader(open(tmp_path / "recognition_table2.csv")))
    assert float(t2[0]["paper_mean_points"]) == 1859.0 and float(t2[1]["paper_accuracy"]) == 61.2
    t3 = list(csv.DictReader(open(tmp_path / "recognition_table3.csv")))
    assert float(t3[0]["paper_accuracy"]) == 45.9 and float(t3[1]["paper_mean_points"]) == 590.6
    md = (tmp_path / "recognition_tables.md").read_text()
    for s in ("Table I", "Table II", "Table III", "Original", "Proposed", "69.6", "80.6"):
        assert s in md
    assert not list(tmp_path.glob("*.tmp"))


# --- commands ----------------------------------------------------------------------------------

@pytest.mark.slow
def test_cli_evaluate_modelnet_and_frames(tmp_path, capsys, test_split):
    from sprintblur.cli import main

    assert main(["evaluate", "--modelnet", str(_data())]) == 0
    out = capsys.readouterr().out
    assert "420 shapes" in out and "person" in out
    persons = test_split.points[test_split.labels == CLASSES.index("person")][:4]
    np.savez(tmp_path / "f.npz", **{f"proposed/{i}": p for i, p in enumerate(persons)},
             **{f"none/{i}": p[:, [1, 2, 0]] for i, p in enumerate(persons)})
    assert main(["evaluate", "--frames", str(tmp_path / "f.npz"), "--repeats", "2", "--out", str(tmp_path / "t")]) == 0
    out = capsys.readouterr().out
    assert "Table I" in out and (tmp_path / "t" / "recognition_table1.csv").exists()
    # The tables of an earlier run are replaced only on request; a folder of other files never.
    assert main(["evaluate", "--frames", str(tmp_path / "f.npz"), "--repeats", "2", "--out", str(tmp_path / "t")]) == 2
    assert "overwrite" in capsys.readouterr().err
    assert main(["evaluate", "--frames", str(tmp_path / "f.npz"), "--repeats", "2", "--out", str(tmp_path / "t"),
                 "--overwrite"]) == 0
    assert main(["evaluate", "--frames", str(tmp_path / "f.npz"), "--out", str(tmp_path)]) == 2
    assert "holds the input" in capsys.readouterr().err
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep")
    assert main(["evaluate", "--frames", str(tmp_path / "f.npz"), "--out", str(tmp_path / "mine"), "--overwrite"]) == 2
    assert "did not write" in capsys.readouterr().err
    assert os.listdir(tmp_path / "mine") == ["notes.txt"]
    np.savez(tmp_path / "bad.npz", oops=persons[0])
    assert main(["evaluate", "--frames", str(tmp_path / "bad.npz")]) == 2
    assert "method" in capsys.readouterr().err


def test_cli_train_help_has_examples(capsys):
    from sprintblur.cli import main

    with pytest.raises(SystemExit) as e:
        main(["train", "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert "examples:" in out and "--stop-after-minutes" in out and "155" in out

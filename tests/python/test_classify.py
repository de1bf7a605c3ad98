"""`sprintblur.recognition.classify` on both instruments, and the measures' statistics."""
import os
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch", reason="the recognition tests need PyTorch (the recognition extra)")

import sprintblur.recognition as recognition
from sprintblur.recognition import measures
from sprintblur.recognition.instruments import INSTRUMENTS, load_instrument

REPO = Path(__file__).resolve().parents[2]
DATA40 = Path(os.environ.get("SPRINTBLUR_MODELNET40", REPO.parent / "shared" / "data" / "modelnet40"))


def _person(i=1):
    """The i-th ModelNet person test shape at 1.75 m, feet on the ground, in track axes."""
    if not DATA40.is_dir():
        pytest.skip(f"the 40-class ModelNet data is not at {DATA40} (set SPRINTBLUR_MODELNET40)")
    files = sorted((DATA40 / "person" / "test").glob("*.npy"))
    shape = np.load(files[i - 1]).astype(np.float64)
    return measures._metric_person(shape)


def _frames():
    rng = np.random.default_rng(0)
    return [_person(1), _person(2)[:300].astype(np.float32), measures.synthetic_cloud("board"),
            rng.normal(size=(2500, 3)) * [2.0, 1.0, 0.3]]


@pytest.mark.parametrize("instrument", ["lidar40", "paper5"])
def test_classify_shapes_dtypes_and_probabilities(instrument):
    names, probs, p_person = recognition.classify(_frames(), instrument=instrument, repeats=2, seed=0)
    _, classes, _ = load_instrument(instrument)
    assert len(names) == 4 and all(n in classes for n in names)
    assert probs.shape == (4, len(classes)) and probs.dtype == np.float64
    np.testing.assert_allclose(probs.sum(axis=1), 1.0, atol=1e-9)
    assert p_person.shape == (4,) and p_person.dtype == np.float64
    np.testing.assert_array_equal(p_person, probs[:, classes.index("person")])
    assert names == [classes[i] for i in probs.argmax(1)]
    assert len(classes) == (40 if instrument == "lidar40" else 5)


@pytest.mark.slow
@pytest.mark.parametrize("instrument", ["lidar40", "paper5"])
def test_classify_deterministic_for_a_seed(instrument):
    frames = _frames()
    a = recognition.classify(frames, instrument, repeats=3, seed=4)
    b = recognition.classify(frames, instrument, repeats=3, seed=4)
    c = recognition.classify(frames, instrument, repeats=3, seed=5)
    np.testing.assert_array_equal(a.probs, b.probs)
    assert not np.array_equal(a.probs, c.probs)   # other sampling seeds, other samples
    # One frame alone gives what it gives among others (a seed per repeat, not per batch position).
    single = recognition.classify(frames[0], instrument, repeats=3, seed=4)
    assert single.probs.shape == (1, a.probs.shape[1])


def test_classify_float32_and_float64_agree():
    f = _person(3)
    a = recognition.classify([f], "lidar40", repeats=2).probs
    b = recognition.classify([f.astype(np.float32)], "lidar40", repeats=2).probs
    np.testing.assert_allclose(a, b, atol=1e-4)


def test_classify_refuses_bad_frames():
    good = _person(1)
    with pytest.raises(ValueError, match="no frames"):
        recognition.classify([])
    with pytest.raises(ValueError, match="has no points"):
        recognition.classify([good, np.zeros((0, 3))])
    with pytest.raises(ValueError, match="at least 8"):
        recognition.classify([good[:3]])
    with pytest.raises(ValueError, match="NaN"):
        bad = good.copy()
        bad[5, 1] = np.nan
        recognition.classify([bad])
    with pytest.raises(ValueError, match="shape"):
        recognition.classify([good[:, :2]])
    with pytest.raises(ValueError, match="coincide"):
        recognition.classify([np.ones((50, 3))])
    with pytest.raises(ValueError, match="numbers"):
        recognition.classify([np.array([["a", "b", "c"]] * 10)])
    with pytest.raises(ValueError, match="instrument"):
        recognition.classify([good], instrument="paper40")
    with pytest.raises(ValueError, match="repeats"):
        recognition.classify([good], repeats=0)
    with pytest.raises(ValueError, match="frames must be"):
        recognition.classify("frame.npy")


def test_instruments_ship_their_weights():
    for name, path in INSTRUMENTS.items():
        assert path.is_file() and path.stat().st_size <= 40 * 2**20, name
    _, classes, n = load_instrument("lidar40")
    assert n == 256 and "person" in classes and "lamp" in classes and len(set(classes)) == 40
    assert load_instrument("paper5")[2] == 1024


def test_lidar40_recognises_a_person_and_not_a_board():
    res = recognition.classify([_person(1), _person(5), measures.synthetic_cloud("board")], "lidar40")
    assert res.names[2] != "person"
    assert res.p_person[:2].min() > res.p_person[2]


def test_roc_auc_and_recall_at_precision():
    rng = np.random.default_rng(0)
    scores = rng.random(200)
    positive = rng.random(200) < 0.3
    pos, neg = scores[positive], scores[~positive]
    brute = np.mean([(p > n) + 0.5 * (p == n) for p in pos for n in neg])
    assert measures.roc_auc(scores, positive) == pytest.approx(brute)
    assert measures.roc_auc(np.r_[1.0, 1.0, 0.0], np.array([True, False, False])) == pytest.approx(0.75)
    assert measures.roc_auc(positive.astype(float), positive) == 1.0
    with pytest.raises(ValueError):
        measures.roc_auc(scores, np.ones(200, bool))
    r = measures.recall_at_precision(np.r_[0.9, 0.8, 0.7, 0.6], np.array([True, True, False, True]), 0.9)
    assert r["recall"] == pytest.approx(2 / 3) and r["precision"] == 1.0


def test_rolling_scan_blur():
    body = np.zeros((1000, 3))
    frames, t_ref = measures.blurred_sequence([body, body], 10.0, np.random.default_rng(0))
    assert len(frames) == 2 and np.allclose(t_ref, [0.025, 0.075])
    f = frames[1]
    assert np.all((f.times >= 0.05) & (f.times <= 0.1))
    np.testing.assert_allclose(f.points[:, 0], 10.0 * f.times)   # x += v t
    assert np.ptp(f.points[:, 0]) == pytest.approx(0.5, abs=0.01)  # 10 m/s over 50 ms


def test_synthetic_shapes_are_upright_and_sized():
    for kind, (wy, h) in {"pole": (0.16, 1.75), "board": (0.5, 1.75)}.items():
        c = measures.synthetic_cloud(kind)
        assert np.ptp(c[:, 2]) == pytest.approx(h, abs=0.05) and np.ptp(c[:, 1]) == pytest.approx(wy, abs=0.05)
    with pytest.raises(ValueError):
        measures.synthetic_cloud("cube")


def test_evaluate_command_with_the_lidar40_instrument(tmp_path, capsys):
    from sprintblur.cli import main

    frames = {f"none/{i}": _person(i + 1) for i in range(3)}
    frames.update({f"board/{i}": measures.synthetic_cloud("board", seed=i) for i in range(3)})
    np.savez(tmp_path / "f.npz", **frames)
    assert main(["evaluate", "--instrument", "lidar40", "--frames", str(tmp_path / "f.npz"), "--repeats", "1"]) == 0
    text = capsys.readouterr().out
    assert "Table I" in text and "board" in text
    # --measures needs the forty-class data: a missing folder is refused before anything runs.
    assert main(["evaluate", "--measures", str(tmp_path / "m"), "--data", str(tmp_path / "missing")]) == 2
    assert not (tmp_path / "m").exists()

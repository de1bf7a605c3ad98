"""The folded inference copy (recognition/inference.py) against the trained model in eval mode."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="the recognition tests need PyTorch (the recognition extra)")

from sprintblur.recognition import data as rdata
from sprintblur.recognition import evaluate as ev
from sprintblur.recognition.inference import InferencePointNet2, fold_model, inference_copy
from sprintblur.recognition.model import CLASSES, PointNet2SSG

REPO = Path(__file__).resolve().parents[2]
DATA = Path(os.environ.get("SPRINTBLUR_MODELNET", REPO.parent / "shared" / "data" / "modelnet40_5class"))


def _data() -> Path:
    """The five-class ModelNet folder; the test is skipped where it is absent."""
    if not DATA.is_dir():
        pytest.skip(f"the ModelNet data is not at {DATA} (set SPRINTBLUR_MODELNET)")
    return DATA
PROB_TOL = 1e-5


@pytest.fixture(scope="module")
def shipped():
    return ev.load_model()


@pytest.fixture(scope="module")
def modelnet_batch():
    split = rdata.load_split(_data(), "test")
    rng = np.random.default_rng(3)
    picks = np.concatenate([rng.choice(np.flatnonzero(split.labels == c), 6, replace=False)
                            for c in range(len(CLASSES))])
    return torch.from_numpy(np.asarray(split.points[picks], dtype=np.float32)), split.labels[picks]


def _reference(model, x, fps_start=None):
    model.eval()
    with torch.no_grad():
        return model(x, fps_start)


def _assert_same(ref_logits, new_logits):
    p_ref, p_new = torch.softmax(ref_logits, 1), torch.softmax(new_logits, 1)
    assert torch.equal(ref_logits.argmax(1), new_logits.argmax(1))
    assert float((p_ref - p_new).abs().max()) <= PROB_TOL


def test_folded_copy_equals_the_shipped_model_on_modelnet(shipped, modelnet_batch):
    model, _ = shipped
    x, labels = modelnet_batch
    ref = _reference(model, x)
    new = fold_model(model)(x)
    _assert_same(ref, new)
    assert float((ref - new).abs().max()) < 1e-4
    # The inputs are real shapes the model knows: most are classified correctly.
    assert (new.argmax(1).numpy() == labels).mean() >= 0.8


def test_folded_copy_equals_a_model_with_random_statistics():
    # Negative and small batch-norm scales, non-zero means, other centre counts, tiles that do
    # not divide the groups, and given FPS starts.
    torch.manual_seed(1)
    model = PointNet2SSG(num_classes=7, centers=(96, 24))
    for m in model.modules():
        if isinstance(m, torch.nn.BatchNorm1d):
            c = m.num_features
            m.weight.data = torch.randn(c)
            m.bias.data = torch.randn(c) * 0.1
            m.running_mean.data = torch.randn(c) * 0.2
            m.running_var.data = torch.rand(c) + 0.05
    x = torch.rand(5, 256, 3) * 2 - 1
    start = torch.tensor([0, 17, 255, 3, 100])
    ref = _reference(model, x, start)
    for tile, workers in ((1, 1), (37, 2), (2048, 3), (2048, 8)):
        _assert_same(ref, fold_model(model, tile_rows=tile, workers=workers)(x, start))
    assert float((ref - fold_model(model)(x, start)).abs().max()) < 1e-4


def test_the_comparison_detects_a_wrong_fold(shipped, modelnet_batch):
    # A copy folded from other statistics must fail the check that the real copy passes.
    model, _ = shipped
    x, _ = modelnet_batch
    ref = _reference(model, x)
    wrong = PointNet2SSG(num_classes=len(CLASSES), centers=model.centers)
    wrong.load_state_dict(model.state_dict())
    wrong.sa2.mlp.pool.bn.running_mean.add_(0.5)
    with pytest.raises(AssertionError):
        _assert_same(ref, fold_model(wrong)(x))


def test_folding_leaves_the_trained_model_and_threads_alone(shipped, modelnet_batch):
    model, _ = shipped
    x, _ = modelnet_batch
    before = {k: v.clone() for k, v in model.state_dict().items()}
    threads = torch.get_num_threads()
    fm = fold_model(model, threads=1)
    out = fm(x[:4])
    assert torch.get_num_threads() == threads
    assert torch.allclose(fold_model(model, workers=2)(x[:4]), fold_model(model, workers=1)(x[:4]), rtol=0, atol=1e-5)
    assert torch.get_num_threads() == threads
    assert not out.requires_grad and out.dtype == torch.float32
    after = model.state_dict()
    assert all(torch.equal(before[k], after[k]) for k in before)
    assert not model.training
    # The copy is separate: changing the trained weights later does not change it.
    copy = fold_model(model)
    ref = copy(x[:4])
    with torch.no_grad():
        model.sa1.mlp.last.weight.mul_(2.0)
    try:
        assert torch.equal(copy(x[:4]), ref)
    finally:
        with torch.no_grad():
            model.sa1.mlp.last.weight.div_(2.0)
    with pytest.raises(RuntimeError):
        copy.train()
    with pytest.raises(ValueError):
        copy(torch.zeros(1, 10, 3))
    assert isinstance(inference_copy(model), InferencePointNet2) and inference_copy(copy) is copy


def _old_evaluate(frames, model, repeats, seed=0, num_points=1024, batch_size=32):
    """evaluate_methods' classification as it was: one batch per repeat through the trained model."""
    rot = ev.up_rotation("z")
    person = CLASSES.index("person")
    preds = np.zeros((repeats, len(frames)), dtype=np.int64)
    probs = np.zeros((repeats, len(frames)))
    model.eval()
    for r in range(repeats):
        rng = np.random.default_rng([seed + r, 0x5B1])
        batch = np.stack([ev.prepare_frame(f, num_points, rng, rot) for f in frames])
        with torch.no_grad():
            logits = torch.cat([model(torch.from_numpy(batch[j:j + batch_size]))
                                for j in range(0, len(batch), batch_size)])
        preds[r] = logits.argmax(1).numpy()
        probs[r] = torch.softmax(logits, 1)[:, person].numpy()
    return preds, probs


@pytest.mark.slow
def test_evaluate_methods_matches_the_old_path_on_small_frames(shipped, modelnet_batch):
    # Two methods, frames smaller and larger than 1,024 points, one empty frame.
    model, classes = shipped
    x, _ = modelnet_batch
    rng = np.random.default_rng(9)
    frames = [x[i].numpy()[rng.choice(1024, 200 + 90 * i, replace=False)] * 1.5 for i in range(9)]
    frames.append(np.concatenate([x[9].numpy(), x[10].numpy()]))
    res = ev.evaluate_methods({"a": frames, "b": frames[::-1]}, model, classes, repeats=3, seed=4)
    for name, fr in (("a", frames), ("b", frames[::-1])):
        preds, probs = _old_evaluate(fr, model, 3, seed=4)
        np.testing.assert_array_equal(res.methods[name].predictions, preds)
        np.testing.assert_allclose(res.methods[name].person_prob, probs, rtol=0, atol=PROB_TOL)
    with_empty = ev.evaluate_methods({"a": frames[:3] + [np.zeros((0, 3))]}, model, classes, repeats=2)
    assert (with_empty.methods["a"].predictions[:, 3] == -1).all()
    np.testing.assert_array_equal(with_empty.methods["a"].predictions[:, :3], _old_evaluate(frames[:3], model, 2)[0])


@pytest.mark.slow
def test_evaluate_methods_matches_the_old_path_on_the_default_recording(shipped):
    from sprintblur import sim

    model, classes = shipped
    rec = sim.default_recording()
    frames = [rec.frame_points(k, mask=rec.labels == 0)[0] for k in range(rec.n_frames)]
    res = ev.evaluate_methods({"runner": frames}, model, classes, repeats=5, seed=0)
    preds, probs = _old_evaluate(frames, model, 5)
    np.testing.assert_array_equal(res.methods["runner"].predictions, preds)
    np.testing.assert_allclose(res.methods["runner"].person_prob, probs, rtol=0, atol=PROB_TOL)

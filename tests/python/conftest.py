import os
import sys
from pathlib import Path

import pytest

# The brute-force references live beside the tests.
sys.path.insert(0, str(Path(__file__).parent))

REPO = Path(__file__).resolve().parents[2]
MODELNET5 = Path(os.environ.get("SPRINTBLUR_MODELNET", REPO.parent / "shared" / "data" / "modelnet40_5class"))
# The shared real data (motion capture, sprint traces): beside the checkout, or where this says.
SHARED_DATA = Path(os.environ.get("SPRINTBLUR_SHARED_DATA", REPO.parent / "shared" / "data"))


def shared_file(*parts) -> Path:
    """A file of the shared data, or a skip naming where it was looked for."""
    path = SHARED_DATA.joinpath(*parts)
    if not path.is_file():
        pytest.skip(f"the shared data file {path} is not there (set SPRINTBLUR_SHARED_DATA)")
    return path


# The expensive objects, made once for the whole run.
@pytest.fixture(scope="session")
def default_rec():
    """The built-in default recording (simulated once, then read from the cache)."""
    from sprintblur.sim import default_recording

    return default_recording()


@pytest.fixture(scope="session")
def modelnet5_test():
    """The five-class ModelNet test split."""
    if not MODELNET5.is_dir():
        pytest.skip(f"the ModelNet data is not at {MODELNET5} (set SPRINTBLUR_MODELNET)")
    pytest.importorskip("torch", reason="the recognition tests need PyTorch (the recognition extra)")
    from sprintblur.recognition import data

    return data.load_split(MODELNET5, "test")


@pytest.fixture(scope="session")
def paper_model():
    """The shipped five-class PointNet++ and its classes."""
    pytest.importorskip("torch", reason="the recognition tests need PyTorch (the recognition extra)")
    from sprintblur.recognition.evaluate import load_model

    return load_model()

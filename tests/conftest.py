"""Test-suite settings shared by every test module."""

import pytest
from hypothesis import settings

# Property tests draw the same examples on every run: CI stays reproducible, and a failure
# seen once is seen again. Tests set their own example counts on top of this profile.
settings.register_profile("geopeg", derandomize=True, deadline=None)
settings.load_profile("geopeg")


@pytest.fixture(autouse=True, scope="session")
def _one_torch_thread():
    """torch on one intra-op thread in every test: the suite runs one process per core
    (xdist), and more threads per process only oversubscribe the cores."""
    import torch

    torch.set_num_threads(1)


@pytest.fixture
def no_weight_caches(tmp_path, monkeypatch):
    """Every pretrained-weights cache pointed at empty temporary folders, so only the files a
    test writes exist (torch hub, the Hugging Face hub, $HOME's ~/.r3m, $GEOPEG_WEIGHTS)."""
    import huggingface_hub.constants as hf

    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "torch"))
    monkeypatch.setattr(hf, "HF_HUB_CACHE", str(tmp_path / "hf"))
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    monkeypatch.delenv("GEOPEG_WEIGHTS", raising=False)

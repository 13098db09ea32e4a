"""Weights files that are not what an encoder loads, for every pretrained encoder and every
format (.safetensors .pt .pth .bin): one line naming the file, what is wrong with it (not
that format, truncated, missing keys: which, shape mismatch: which) and what the encoder
expects. Every file here is written by the test; nothing is downloaded."""

from __future__ import annotations

import pytest
import torch
import torchvision
from safetensors.torch import save_file
from torch import nn

from geopeg.errors import GeopegError
from geopeg.policies.encoders import ENCODERS, make_encoder
from geopeg.policies.weights import WeightsKind, fit_problems, library_load

PRETRAINED = [n for n, e in ENCODERS.items() if e.pretrained]
SCRATCH = [n for n, e in ENCODERS.items() if not e.pretrained]
SUFFIXES = (".safetensors", ".pt", ".pth", ".bin")
GARBAGE = bytes(range(7, 71)) * 8  # neither a zip, a pickle nor a safetensors header


pytestmark = pytest.mark.usefixtures("no_weight_caches")  # only the files written here


@pytest.fixture(scope="module")
def resnet50_state() -> dict[str, torch.Tensor]:
    return torchvision.models.resnet50(weights=None).state_dict()


def _refused(name: str, path, *needles: str, **kw) -> str:
    with pytest.raises(GeopegError) as err:
        make_encoder(name, weights=str(path), image_size=32, **kw)
    msg = str(err.value)
    assert "\n" not in msg, msg
    assert msg.startswith(f"weights file {path} for encoder {name!r}: "), msg
    assert f"; {name} expects " in msg, msg  # what the encoder does take
    for needle in needles:
        assert needle in msg, (needle, msg)
    return msg


def _save(state: dict, path) -> None:
    if path.suffix == ".safetensors":
        save_file({k: v.contiguous() for k, v in state.items()}, str(path))
    else:
        torch.save(state, path)


@pytest.mark.parametrize("suffix", SUFFIXES)
@pytest.mark.parametrize("name", PRETRAINED)
def test_garbage_bytes(tmp_path, name, suffix):
    path = tmp_path / f"weights{suffix}"
    path.write_bytes(GARBAGE)
    _refused(name, path, "not weights: neither safetensors nor torch's format")


@pytest.mark.parametrize("suffix", SUFFIXES)
@pytest.mark.parametrize("name", PRETRAINED)
def test_truncated_file(tmp_path, name, suffix):
    path = tmp_path / f"weights{suffix}"
    _save({"w": torch.arange(4096.0)}, path)
    whole = path.read_bytes()
    path.write_bytes(whole[: len(whole) // 2])
    _refused(name, path, "truncated", f"{len(whole) // 2} bytes")


def test_truncated_bare_pickle(tmp_path):
    path = tmp_path / "old.pth"  # torch's format before the zip archive (torch < 1.6)
    torch.save({"w": torch.arange(4096.0)}, path, _use_new_zipfile_serialization=False)
    path.write_bytes(path.read_bytes()[:3000])
    _refused("imagenet-resnet50", path, "truncated")


def test_a_file_of_the_other_format(tmp_path):
    named_pth = tmp_path / "really_safetensors.pth"
    save_file({"w": torch.zeros(3)}, str(named_pth))
    _refused("imagenet-resnet50", named_pth, "a safetensors file under a torch suffix",
             "rename it really_safetensors.safetensors")  # fmt: skip
    named_st = tmp_path / "really_torch.safetensors"
    torch.save({"w": torch.zeros(3)}, named_st)
    _refused("clip-resnet50", named_st, "a torch file under a safetensors suffix")


def test_other_suffixes_empty_files_and_folders(tmp_path):
    npz = tmp_path / "w.npz"
    npz.write_bytes(GARBAGE)
    _refused("mae-vit-b16", npz, "unknown suffix '.npz'; use one of .safetensors, .pt, .pth, .bin")
    empty = tmp_path / "empty.pth"
    empty.write_bytes(b"")
    _refused("r3m-resnet50", empty, "empty (0 bytes)")
    with pytest.raises(GeopegError, match="is a folder; give the file inside it"):
        make_encoder("imagenet-resnet50", weights=str(tmp_path))


def test_a_pickled_module_is_not_a_state_dict(tmp_path):
    path = tmp_path / "module.pt"
    torch.save(nn.Linear(2, 2), path)  # the whole object, not its state dict
    _refused("imagenet-resnet50", path, "holds pickled objects, not only tensors",
             "save model.state_dict() instead")  # fmt: skip
    nested = tmp_path / "nested.pth"
    torch.save({"epoch": 3, "weights": {"w": torch.zeros(1)}}, nested)
    _refused("imagenet-resnet50", nested, "holds non-tensor entries ('epoch', 'weights')")


@pytest.mark.parametrize("suffix", [".safetensors", pytest.param(".pth", marks=pytest.mark.slow)])
def test_wrong_architecture_names_the_keys_and_shapes(tmp_path, suffix, resnet50_state):
    path = tmp_path / f"resnet18{suffix}"  # another network's real state dict
    _save(torchvision.models.resnet18(weights=None).state_dict(), path)
    msg = _refused("imagenet-resnet50", path,
                   "missing 165 of the 320 keys it needs (layer1.0.conv3.weight, layer1.0.bn3",
                   "shape mismatch: layer1.0.conv1.weight is (64, 64, 3, 3) in the file, "
                   "(64, 64, 1, 1) in the encoder (and 23 more shapes)")  # fmt: skip
    assert "unexpected" not in msg  # every key of resnet18 is one of resnet50's
    edited = dict(resnet50_state)
    del edited["fc.bias"], edited["fc.weight"]
    edited["layer4.2.bn3.bias"] = torch.zeros(7)
    edited["head.proj"] = torch.zeros(1)
    path = tmp_path / f"edited{suffix}"
    _save(edited, path)
    _refused("imagenet-resnet50", path, "missing 2 of the 320 keys it needs (fc.weight, fc.bias)",
             "1 unexpected keys (head.proj)",
             "shape mismatch: layer4.2.bn3.bias is (7) in the file, (2048) in the encoder")  # fmt: skip


def test_a_state_dict_without_batch_norm_counters_loads(tmp_path, resnet50_state):
    path = tmp_path / "resnet50-no-counters.safetensors"  # as re-saved from a torch<0.4 file
    _save({k: v for k, v in resnet50_state.items() if "num_batches_tracked" not in k}, path)
    enc = make_encoder("imagenet-resnet50", weights=str(path))
    assert torch.equal(enc.backbone.conv1.weight, resnet50_state["conv1.weight"])


def test_r3m_in_both_formats(tmp_path, resnet50_state):
    flat = {"module.convnet." + k: v for k, v in resnet50_state.items()}
    st = tmp_path / "r3m.safetensors"
    _save(flat, st)  # as .safetensors: the 'r3m' state dict alone
    enc = make_encoder("r3m-resnet50", weights=str(st))
    assert torch.equal(enc.backbone.convnet.conv1.weight, resnet50_state["conv1.weight"])
    pt = tmp_path / "model.pt"
    torch.save({"r3m": {k.replace("module.convnet.", "module.other."): v for k, v in flat.items()}},
               pt)  # fmt: skip
    _refused("r3m-resnet50", pt, "no key starts with module.convnet. (320 keys: "
             "module.other.conv1.weight, module.other.bn1.weight")  # fmt: skip
    partial = tmp_path / "partial.safetensors"  # R3M's prefix, too few keys: which are missing
    _save({k: v for k, v in flat.items() if "layer4" not in k}, partial)
    _refused("r3m-resnet50", partial, "missing 50 of the 318 keys it needs (layer4.0.conv1.weight")
    torch.save({"state_dict": {}}, pt)
    _refused("r3m-resnet50", pt, "not an R3M checkpoint (no 'r3m' key; it holds ['state_dict'])")


def test_library_loaded_encoders_explain_what_the_library_refused(tmp_path):
    """open_clip and timm read their files themselves; when they fail, the file is compared
    with the network here (stand-ins for both: a tiny net and a loader that fails)."""
    kind = WeightsKind("tiny", "a Linear(2, 2) state dict")
    net = nn.Linear(2, 2)
    path = tmp_path / "tiny.safetensors"
    save_file({"weight": torch.zeros(3, 2), "extra": torch.zeros(1)}, str(path))

    def load():
        return net.load_state_dict(torch.load(path))  # how a library would fail: a traceback

    with pytest.raises(GeopegError) as err:
        library_load(kind, path, load, net.state_dict)
    assert str(err.value) == (
        f"weights file {path} for encoder 'tiny': missing 1 of the 2 keys it needs (bias); "
        "1 unexpected keys (extra); shape mismatch: weight is (3, 2) in the file, (2, 2) in the "
        "encoder; tiny expects a Linear(2, 2) state dict"
    )
    save_file(net.state_dict(), str(path))  # fits, yet the library fails: its own reason

    def refuse():
        raise KeyError("logit_scale")

    with pytest.raises(
        GeopegError, match=r"the library cannot load it \(KeyError: 'logit_scale'\)"
    ):
        library_load(kind, path, refuse, net.state_dict)
    assert library_load(kind, path, lambda: "loaded", net.state_dict) == "loaded"


def test_position_embeddings_the_loaders_resample_may_differ():
    expected = {"pos_embed": torch.zeros(1, 5, 8), "w": torch.zeros(8)}
    state = {"pos_embed": torch.zeros(1, 197, 8), "w": torch.zeros(8)}
    assert fit_problems(state, expected, resampled=("pos_embed",)) == []
    assert fit_problems(state, expected) == [
        "shape mismatch: pos_embed is (1, 197, 8) in the file, (1, 5, 8) in the encoder"
    ]


@pytest.mark.parametrize("name", SCRATCH)
def test_scratch_encoders_refuse_a_weights_file(tmp_path, name):
    path = tmp_path / "w.pth"
    torch.save({}, path)
    with pytest.raises(GeopegError, match=f"encoder '{name}' trains from scratch") as err:
        make_encoder(name, weights=str(path))
    assert "choose a pretrained encoder (imagenet-resnet50" in str(err.value)
    if name == "resnet18-slim":  # a saved policy's own weights replace any file: not refused
        make_encoder(name, weights=str(path), load_weights=False)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["clip-resnet50", "mae-vit-b16"])
def test_library_encoders_given_another_network(tmp_path, name):
    path = tmp_path / "resnet18.safetensors"
    _save(torchvision.models.resnet18(weights=None).state_dict(), path)
    msg = _refused(name, path, "missing ", " unexpected keys (")
    assert "unexpected keys (bn1.num_batches_tracked" in msg  # resnet18's, which it lacks


@pytest.mark.slow  # builds each pretrained network (ViT-B/16s, open_clip's) four times
@pytest.mark.parametrize("suffix", SUFFIXES)
@pytest.mark.parametrize("name", PRETRAINED)
def test_every_pretrained_encoder_refuses_another_networks_file(tmp_path, name, suffix):
    """A real ResNet-18 state dict, in every format, given to every pretrained encoder: one
    line naming the keys it lacks (R3M's torch format: that it is no R3M checkpoint)."""
    path = tmp_path / f"resnet18{suffix}"
    _save(torchvision.models.resnet18(weights=None).state_dict(), path)
    if name == "r3m-resnet50" and suffix != ".safetensors":
        _refused(name, path, "not an R3M checkpoint (no 'r3m' key")
    elif name == "r3m-resnet50":
        _refused(name, path, "no key starts with module.convnet. (122 keys: ")
    else:
        _refused(name, path, "missing ", " keys it needs (")

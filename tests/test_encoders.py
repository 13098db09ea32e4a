"""Encoders: registry, input conventions, frozen/fine-tuned, and loading each library's
pretrained-weights format through the real code path from stand-in weight files."""

from __future__ import annotations

import pytest
import torch
import torchvision

from geopeg.errors import GeopegError
from geopeg.policies.encoders import ENCODERS, make_encoder
from geopeg.policies.weights import R3M_PREFIX

PRETRAINED = [n for n, e in ENCODERS.items() if e.pretrained]


pytestmark = pytest.mark.usefixtures("no_weight_caches")  # only the stand-ins exist


def _hf_file(tmp_path, repo: str, filename: str):
    """Where huggingface_hub's cache keeps ``repo``'s ``filename`` (refs/main -> snapshot)."""
    root = tmp_path / "hf" / ("models--" + repo.replace("/", "--"))
    (root / "refs").mkdir(parents=True)
    (root / "refs" / "main").write_text("0" * 40)
    path = root / "snapshots" / ("0" * 40) / filename
    path.parent.mkdir(parents=True)
    return path


def test_unknown_encoder_lists_valid_names():
    with pytest.raises(GeopegError, match="valid encoders: resnet18, resnet50") as err:
        make_encoder("resnet19")
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("name", PRETRAINED)
def test_missing_weights_say_what_to_fetch(name):
    with pytest.raises(GeopegError, match="cannot download") as err:
        make_encoder(name, image_size=32)
    msg = str(err.value)
    assert "fetch" in msg and "save it as" in msg and "\n" not in msg


def test_scratch_encoders_cannot_be_frozen():
    with pytest.raises(GeopegError, match="no pretrained weights"):
        make_encoder("resnet18", frozen=True)


def test_scratch_resnet_any_size_and_pooling():
    enc = make_encoder("resnet18")
    assert not enc.frozen and all(p.requires_grad for p in enc.parameters())
    for size in (40, 84):
        assert enc(torch.rand(2, 3, size, size)).shape == (2, 512)
    ss = make_encoder("resnet18-slim", width=8)
    out = ss(torch.rand(2, 3, 64, 64))
    assert out.shape == (2, ss.embed_dim) == (2, 64)
    assert out.abs().max() <= 1.0  # keypoints are expected coordinates in [-1, 1]


def _check_loaded(enc, reference: dict[str, torch.Tensor], key: str, dim: int, size: int = 64):
    got = dict(enc.backbone.named_parameters())[key]
    assert torch.equal(got, reference[key]), f"{key} was not loaded from the stand-in file"
    assert enc.embed_dim == dim and enc.frozen
    assert not any(p.requires_grad for p in enc.parameters())
    out = enc(torch.rand(1, 3, size, size))
    assert out.shape == (1, dim) and torch.isfinite(out).all()


@pytest.mark.parametrize("width", [4, 16])
def test_slim_shortcuts_compute_the_strided_1x1_conv_and_train_on_one_thread(width):
    # Narrow shortcuts subsample then convolve (a oneDNN fault on AVX2 CPUs, see
    # encoders._BasicBlock.shortcut); both paths must give the strided conv's numbers, and a
    # channels_last backward on one thread (where the fault struck) must finish.
    from geopeg.policies.encoders import _BasicBlock

    torch.manual_seed(0)
    block = _BasicBlock(width, 2 * width, 2)
    x = torch.rand(3, width, 15, 15)
    conv, bn = block.down
    torch.testing.assert_close(block.shortcut(x), bn(conv(x)), rtol=1e-5, atol=1e-5)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        enc = make_encoder("resnet18-slim", False, None, 224, False, width=width)
        img = torch.rand(6, 3, 64, 64).contiguous(memory_format=torch.channels_last)
        enc(img).sum().backward()
    finally:
        torch.set_num_threads(threads)
    assert all(p.grad is not None for p in enc.parameters())


def test_imagenet_resnet50_from_torch_hub_cache(tmp_path):
    ref = torchvision.models.resnet50().state_dict()
    hub = tmp_path / "torch" / "hub" / "checkpoints"
    hub.mkdir(parents=True)
    torch.save(ref, hub / "resnet50-0676ba61.pth")
    enc = make_encoder("imagenet-resnet50")
    _check_loaded(enc, ref, "conv1.weight", 2048)
    enc.train()  # frozen batch norm must stay in eval mode
    assert not enc.backbone.training


def test_r3m_checkpoint_format_and_input_scale(tmp_path, monkeypatch):
    net = torchvision.models.resnet50()
    state = {R3M_PREFIX + k: v for k, v in net.state_dict().items()}
    state["module.lang_enc.weight"] = torch.zeros(3)  # language head: must be ignored
    path = tmp_path / "weights" / "r3m_50" / "model.pt"
    path.parent.mkdir(parents=True)
    torch.save({"r3m": state}, path)
    monkeypatch.setenv("GEOPEG_WEIGHTS", str(tmp_path / "weights"))
    enc = make_encoder("r3m-resnet50")
    ref = {"convnet." + k: v for k, v in net.state_dict().items()}
    _check_loaded(enc, ref, "convnet.conv1.weight", 2048)
    assert enc.scale == 255.0  # R3M takes [0, 255] and normalises inside
    x = torch.rand(1, 3, 32, 32)
    net.fc = torch.nn.Identity()
    net.eval()
    mean = torch.tensor([0.485, 0.456, 0.406]).view(1, 3, 1, 1)
    std = torch.tensor([0.229, 0.224, 0.225]).view(1, 3, 1, 1)
    torch.testing.assert_close(enc(x), net((x - mean) / std), atol=1e-4, rtol=1e-4)


def test_r3m_rejects_non_r3m_pickle(tmp_path):
    path = tmp_path / "model.pt"
    torch.save({"state_dict": {}}, path)
    with pytest.raises(GeopegError, match="not an R3M checkpoint"):
        make_encoder("r3m-resnet50", weights=str(path))


def test_clip_resnet50_from_hf_cache(tmp_path):
    open_clip = pytest.importorskip("open_clip")
    from safetensors.torch import save_file

    model = open_clip.create_model("RN50-quickgelu")
    ref = {k: v.contiguous() for k, v in model.state_dict().items()}
    save_file(
        ref, str(_hf_file(tmp_path, "timm/resnet50_clip.openai", "open_clip_model.safetensors"))
    )
    enc = make_encoder("clip-resnet50")
    vis = {k.removeprefix("visual."): v for k, v in ref.items() if k.startswith("visual.")}
    _check_loaded(enc, vis, "conv1.weight", 1024)
    assert enc.resize == 224  # CLIP's attention pool is fixed at 7 x 7
    assert torch.allclose(enc.mean.flatten(), torch.tensor([0.48145466, 0.4578275, 0.40821073]))


def test_mae_vit_from_hf_cache_with_pos_embed_resize(tmp_path):
    timm = pytest.importorskip("timm")
    from safetensors.torch import save_file

    ref = timm.create_model(
        "vit_base_patch16_224.mae", pretrained=False, num_classes=0
    ).state_dict()
    save_file(ref, str(_hf_file(tmp_path, "timm/vit_base_patch16_224.mae", "model.safetensors")))
    enc = make_encoder("mae-vit-b16", image_size=32)  # 2 x 2 patches: fast on CPU
    _check_loaded(enc, ref, "patch_embed.proj.weight", 768)
    assert enc.backbone.pos_embed.shape[1] == 1 + 4


def test_weights_argument_wins_and_missing_path_fails(tmp_path):
    ref = torchvision.models.resnet50().state_dict()
    path = tmp_path / "mine.pth"
    torch.save(ref, path)
    enc = make_encoder("imagenet-resnet50", weights=str(path))
    _check_loaded(enc, ref, "layer1.0.conv1.weight", 2048)
    with pytest.raises(GeopegError, match="does not exist"):
        make_encoder("imagenet-resnet50", weights=str(tmp_path / "nope.pth"))


@pytest.mark.slow
def test_imagenet_vit_from_torch_hub_cache_interpolated(tmp_path):
    ref = torchvision.models.vit_b_16().state_dict()
    hub = tmp_path / "torch" / "hub" / "checkpoints"
    hub.mkdir(parents=True)
    torch.save(ref, hub / "vit_b_16-c867db91.pth")
    enc = make_encoder("imagenet-vit-b16", image_size=32)
    _check_loaded(enc, ref, "conv_proj.weight", 768)


@pytest.mark.slow
def test_clip_vit_from_geopeg_weights(tmp_path, monkeypatch):
    open_clip = pytest.importorskip("open_clip")
    from safetensors.torch import save_file

    ref = {
        k: v.contiguous()
        for k, v in open_clip.create_model("ViT-B-16-quickgelu").state_dict().items()
    }
    (tmp_path / "w").mkdir()
    save_file(ref, str(tmp_path / "w" / "clip-vit-b16.safetensors"))
    monkeypatch.setenv("GEOPEG_WEIGHTS", str(tmp_path / "w"))
    enc = make_encoder("clip-vit-b16", image_size=32)
    vis = {k.removeprefix("visual."): v for k, v in ref.items() if k.startswith("visual.")}
    _check_loaded(enc, vis, "conv1.weight", 512)


def test_slim_resnet18_at_width_64_is_resnet18s_layout():
    """results/learning-curves' zr-width64 and zr-resnet18 rows differ only in weight init:
    the same parameters, shape for shape in order, and the same (B, 64) spatial-softmax
    output; the inits differ (PyTorch's default against torchvision's Kaiming fan-out)."""
    slim = make_encoder("resnet18-slim", image_size=84, width=64, pool="spatial-softmax")
    full = make_encoder("resnet18", image_size=84, pool="spatial-softmax")
    shapes = [[tuple(p.shape) for p in e.backbone.parameters()] for e in (slim, full)]
    assert shapes[0] == shapes[1] and len(shapes[0]) == 62
    x = torch.randn(2, 3, 84, 84)
    assert slim.backbone(x).shape == full.backbone(x).shape == (2, 64)
    first = [next(e.backbone.parameters()).detach().std().item() for e in (slim, full)]
    assert first[0] > 1.5 * first[1]  # the stems' inits differ (about 0.047 against 0.026)

"""Image encoders: the paper's eight, plus a slim ResNet-18 for CPU training.

Every encoder maps float images ``(N, 3, H, W)`` in ``[0, 1]`` to embeddings ``(N, D)``
(``encoder.embed_dim``) and applies its *own* input normalisation: ImageNet mean/std,
CLIP's mean/std, or R3M's convention of ``[0, 255]`` inputs (R3M normalises internally).
ViTs resize to their ``image_size`` (default 224, any multiple of 16 — the position
embeddings are interpolated); ResNets take any size.

Pretrained weights are never downloaded; where they are looked up and how a missing or
wrong file is reported: ``policies/weights.py``. The from-scratch ResNets load no file:
``weights=`` is refused for them. open_clip and timm are optional extras, imported inside
their builders.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import nn

from geopeg.errors import GeopegError
from geopeg.policies.weights import (
    checkpoint_state,
    hf_weights,
    library_load,
    load_checked,
    r3m_weights,
    torchvision_weights,
)

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
CLIP_MEAN = (0.48145466, 0.4578275, 0.40821073)
CLIP_STD = (0.26862954, 0.26130258, 0.27577711)


class Encoder(nn.Module):
    """A backbone plus its input convention. ``forward((N, 3, H, W) in [0, 1]) -> (N, D)``.

    A frozen encoder has ``requires_grad=False`` everywhere, stays in eval mode (so batch
    norm statistics never move) and runs under ``no_grad``.
    """

    def __init__(
        self,
        name: str,
        backbone: nn.Module,
        embed_dim: int,
        mean: tuple[float, ...] = (0.0, 0.0, 0.0),
        std: tuple[float, ...] = (1.0, 1.0, 1.0),
        scale: float = 1.0,
        resize: int | None = None,
        frozen: bool = False,
    ) -> None:
        super().__init__()
        self.name, self.embed_dim, self.scale, self.resize = name, int(embed_dim), scale, resize
        self.backbone = backbone
        # Not persistent: constants of the encoder kind, not learnt state.
        self.register_buffer("mean", torch.tensor(mean).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(std).view(1, 3, 1, 1), persistent=False)
        self.frozen = frozen
        if frozen:
            self.backbone.requires_grad_(False)
            self.backbone.eval()

    def train(self, mode: bool = True) -> Encoder:
        super().train(mode)
        if self.frozen:
            self.backbone.eval()
        return self

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.resize is not None and tuple(x.shape[-2:]) != (self.resize, self.resize):
            x = F.interpolate(
                x, size=(self.resize, self.resize), mode="bilinear", align_corners=False
            )
        x = (x * self.scale - self.mean.to(x.dtype)) / self.std.to(x.dtype)
        if self.frozen:
            with torch.no_grad():
                return self.backbone(x)
        return self.backbone(x)


class SpatialSoftmax(nn.Module):
    """Feature map ``(N, C, h, w)`` -> expected 2-D keypoint positions ``(N, 2 * num_kp)``
    (as robomimic's visual encoders use: keeps *where* things are, which global average
    pooling throws away)."""

    def __init__(self, in_channels: int, num_kp: int = 32) -> None:
        super().__init__()
        self.proj = nn.Conv2d(in_channels, num_kp, kernel_size=1)
        self.num_kp = num_kp

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.proj(x)
        n, k, h, w = x.shape
        attn = torch.softmax(x.float().flatten(2), dim=-1)  # (N, K, h*w)
        ys = torch.linspace(-1, 1, h, device=x.device)
        xs = torch.linspace(-1, 1, w, device=x.device)
        grid_y, grid_x = torch.meshgrid(ys, xs, indexing="ij")
        kx = (attn * grid_x.reshape(1, 1, -1)).sum(-1)
        ky = (attn * grid_y.reshape(1, 1, -1)).sum(-1)
        return torch.stack([kx, ky], dim=-1).reshape(n, 2 * k)


def _pool(trunk: nn.Module, channels: int, pool: str) -> tuple[nn.Module, int]:
    if pool == "avg":
        return nn.Sequential(trunk, nn.AdaptiveAvgPool2d(1), nn.Flatten()), channels
    if pool == "spatial-softmax":
        return nn.Sequential(trunk, SpatialSoftmax(channels, 32)), 64
    raise GeopegError(f"unknown pool {pool!r}; valid: avg, spatial-softmax")


# --- builders: (frozen, weights, image_size, load_weights, **kw) -> Encoder -------


def _scratch_resnet(arch: str, dim: int):
    def build(frozen, weights, image_size, load_weights, pool="avg", **_):
        import torchvision

        net = getattr(torchvision.models, arch)(weights=None)
        trunk = nn.Sequential(*list(net.children())[:-2])  # drop avgpool and fc
        backbone, embed = _pool(trunk, dim, pool)
        return Encoder(arch, backbone, embed, IMAGENET_MEAN, IMAGENET_STD, frozen=frozen)

    return build


NARROW_SHORTCUT = 8  # shortcuts over fewer input channels take the subsampling path below


class _BasicBlock(nn.Module):
    def __init__(self, cin: int, cout: int, stride: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(cout)
        self.conv2 = nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(cout)
        self.down = None
        if stride != 1 or cin != cout:
            self.down = nn.Sequential(
                nn.Conv2d(cin, cout, 1, stride, bias=False), nn.BatchNorm2d(cout)
            )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = F.relu(self.bn1(self.conv1(x)))
        out = self.bn2(self.conv2(out))
        return F.relu(out + (x if self.down is None else self.shortcut(x)))

    def shortcut(self, x: torch.Tensor) -> torch.Tensor:
        """The downsampling shortcut: 1x1 conv at the block's stride, then batch norm."""
        conv, bn = self.down
        if conv.stride != (1, 1) and conv.in_channels < NARROW_SHORTCUT:
            # A strided 1x1 conv is the 1x1 conv of every stride-th pixel: the same values
            # without oneDNN's strided 1x1 kernel, whose backward over 2-7 channels_last
            # channels corrupts the heap (one thread) or hangs (two) on AVX2-only CPUs
            # (AMD EPYC, torch 2.14.1). Only slim widths below 8 build such a shortcut.
            sy, sx = conv.stride
            return bn(F.conv2d(x[:, :, ::sy, ::sx], conv.weight))
        return bn(conv(x))


def _slim_resnet18(
    frozen, weights, image_size, load_weights, width=32, pool="spatial-softmax", **_
):
    """ResNet-18's layout (2-2-2-2 basic blocks, stride 32) at ``width`` base channels
    (torchvision's is 64): ~1/4 of the FLOPs at width 32, for training on CPUs."""
    w = [width, 2 * width, 4 * width, 8 * width]
    layers: list[nn.Module] = [
        nn.Conv2d(3, w[0], 7, 2, 3, bias=False),
        nn.BatchNorm2d(w[0]),
        nn.ReLU(inplace=True),
        nn.MaxPool2d(3, 2, 1),
    ]
    cin = w[0]
    for i, c in enumerate(w):
        layers += [_BasicBlock(cin, c, 1 if i == 0 else 2), _BasicBlock(c, c, 1)]
        cin = c
    backbone, embed = _pool(nn.Sequential(*layers), w[-1], pool)
    return Encoder("resnet18-slim", backbone, embed, IMAGENET_MEAN, IMAGENET_STD, frozen=frozen)


def _imagenet_resnet50(frozen, weights, image_size, load_weights, **_):
    import torchvision

    enum = torchvision.models.ResNet50_Weights.IMAGENET1K_V1
    found = load_weights and torchvision_weights("imagenet-resnet50", "ResNet-50", enum, weights)
    net = torchvision.models.resnet50(weights=None)  # built once the file is known to be read
    if found:
        load_checked(*found, net)
    net.fc = nn.Identity()
    return Encoder("imagenet-resnet50", net, 2048, IMAGENET_MEAN, IMAGENET_STD, frozen=frozen)


def _check_vit_size(name: str, image_size: int) -> None:
    if image_size % 16 != 0 or image_size < 16:
        raise GeopegError(f"{name} needs image_size a multiple of 16 (got {image_size}); use 224")


def _imagenet_vit_b16(frozen, weights, image_size, load_weights, **_):
    import torchvision
    from torchvision.models.vision_transformer import interpolate_embeddings

    _check_vit_size("imagenet-vit-b16", image_size)
    enum = torchvision.models.ViT_B_16_Weights.IMAGENET1K_V1
    found = load_weights and torchvision_weights("imagenet-vit-b16", "ViT-B/16", enum, weights)
    net = torchvision.models.vit_b_16(weights=None, image_size=image_size)
    if found:
        load_checked(
            *found, net,
            resampled=("encoder.pos_embedding",),  # 224 px in the file, image_size here
            prepare=lambda s: interpolate_embeddings(image_size, 16, s) if image_size != 224 else s,
        )  # fmt: skip
    net.heads = nn.Identity()
    mean, std = IMAGENET_MEAN, IMAGENET_STD
    return Encoder("imagenet-vit-b16", net, 768, mean, std, resize=image_size, frozen=frozen)


# open_clip model names with OpenAI's weights (QuickGELU) and their HF hub repos.
_CLIP = {
    "clip-resnet50": ("RN50-quickgelu", "timm/resnet50_clip.openai"),
    "clip-vit-b16": ("ViT-B-16-quickgelu", "timm/vit_base_patch16_clip_224.openai"),
}
_CLIP_FILES = ("open_clip_model.safetensors", "open_clip_pytorch_model.bin")
# Position embeddings the loaders resample to the requested image size (any shape loads).
_CLIP_RESAMPLED = ("positional_embedding", "visual.positional_embedding",
                   "visual.attnpool.positional_embedding")  # fmt: skip


def _clip(name: str):
    def build(frozen, weights, image_size, load_weights, **_):
        try:
            import open_clip
        except ImportError as err:
            raise GeopegError(f"{name} needs open_clip: pip install 'geopeg[pretrained]'") from err
        model_name, repo = _CLIP[name]
        kwargs = {}
        if name == "clip-vit-b16":
            _check_vit_size(name, image_size)
            kwargs["force_image_size"] = image_size  # open_clip resizes the pos-embedding
        else:
            image_size = 224  # the attention-pool of CLIP's ResNet is fixed at 7x7

        def create(pretrained: str | None = None) -> nn.Module:
            return open_clip.create_model_and_transforms(
                model_name, pretrained=pretrained, weights_only=True, **kwargs
            )[0]

        if load_weights:
            what = f"open_clip's {model_name} state dict"
            kind, path = hf_weights(name, weights, repo, _CLIP_FILES, ("safetensors", "bin"), what)
            model = library_load(
                kind, path, lambda: create(str(path)), lambda: create().state_dict(),
                unwrap=checkpoint_state, resampled=_CLIP_RESAMPLED,
            )  # fmt: skip
        else:
            model = create()
        visual = model.visual
        return Encoder(
            name, visual, visual.output_dim, CLIP_MEAN, CLIP_STD, resize=image_size, frozen=frozen
        )

    return build


_MAE_REPO, _MAE_FILES = "timm/vit_base_patch16_224.mae", ("model.safetensors", "pytorch_model.bin")


def _mae_vit_b16(frozen, weights, image_size, load_weights, **_):
    try:
        import timm
    except ImportError as err:
        raise GeopegError("mae-vit-b16 needs timm: pip install 'geopeg[pretrained]'") from err
    name = "mae-vit-b16"
    _check_vit_size(name, image_size)

    def create(file: Path | None = None) -> nn.Module:
        # timm's own loader reads the file and resamples the position embedding to img_size.
        return timm.create_model(
            "vit_base_patch16_224.mae", pretrained=file is not None, num_classes=0,
            img_size=image_size, pretrained_cfg_overlay={"file": str(file)} if file else {},
        )  # fmt: skip

    if load_weights:
        what, exts = f"timm's {_MAE_REPO[5:]} state dict", ("safetensors", "pth")
        kind, path = hf_weights(name, weights, _MAE_REPO, _MAE_FILES, exts, what)
        net = library_load(
            kind, path, lambda: create(path), lambda: create().state_dict(),
            unwrap=checkpoint_state, resampled=("pos_embed",),
        )  # fmt: skip
    else:
        net = create()
    feat = net.num_features
    return Encoder(name, net, feat, IMAGENET_MEAN, IMAGENET_STD, resize=image_size, frozen=frozen)


class _R3MNet(nn.Module):
    """R3M's ResNet-50 with its own preprocessing: inputs in [0, 255], divided by 255 and
    ImageNet-normalised inside (as ``r3m.R3M.forward`` does)."""

    def __init__(self) -> None:
        super().__init__()
        import torchvision

        self.convnet = torchvision.models.resnet50(weights=None)
        self.convnet.fc = nn.Identity()
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x / 255.0
        return self.convnet((x - self.mean.to(x.dtype)) / self.std.to(x.dtype))


def _r3m_resnet50(frozen, weights, image_size, load_weights, **_):
    found = load_weights and r3m_weights(weights)  # the file is read before the net is built
    net = _R3MNet()
    if found:
        load_checked(*found, net.convnet)
    # Inputs reach _R3MNet in [0, 255]; it normalises itself.
    return Encoder("r3m-resnet50", net, 2048, scale=255.0, frozen=frozen)


class EncoderEntry(NamedTuple):
    """One encoder: how to build it, and how the report names it."""

    build: Callable[..., Encoder]
    pretrained: bool
    """Loads a weights file; pretrained encoders are frozen by default (as in the paper)."""
    display: str
    """Row label in the report (the paper's name where it has the encoder)."""
    paper_row: str | None = None
    """The row of the paper's tables (assets/paper_results/*.csv) this encoder is compared
    with: its own, or the full model for geopeg's slim CPU variant; None: no such row."""


ENCODERS: dict[str, EncoderEntry] = {
    "resnet18": EncoderEntry(_scratch_resnet("resnet18", 512), False,
                             "Non-pretrained ResNet-18", "Non-pretrained ResNet-18"),
    "resnet50": EncoderEntry(_scratch_resnet("resnet50", 2048), False,
                             "Non-pretrained ResNet-50", "Non-pretrained ResNet-50"),
    # geopeg's narrow CPU variant: not the paper's model, compared with its full ResNet-18
    "resnet18-slim": EncoderEntry(_slim_resnet18, False, "Non-pretrained ResNet-18 (slim)",
                                  "Non-pretrained ResNet-18"),
    "imagenet-resnet50": EncoderEntry(_imagenet_resnet50, True, "ImageNet ResNet-50",
                                      "ImageNet ResNet-50"),
    "imagenet-vit-b16": EncoderEntry(_imagenet_vit_b16, True, "ImageNet ViT-B/16",
                                     "ImageNet ViT-B/16"),
    "clip-resnet50": EncoderEntry(_clip("clip-resnet50"), True, "CLIP ResNet-50",
                                  "CLIP ResNet-50"),
    "clip-vit-b16": EncoderEntry(_clip("clip-vit-b16"), True, "CLIP ViT-B/16", "CLIP ViT-B/16"),
    "mae-vit-b16": EncoderEntry(_mae_vit_b16, True, "MAE ViT-B/16", "MAE ViT-B/16"),
    "r3m-resnet50": EncoderEntry(_r3m_resnet50, True, "R3M ResNet-50", "R3M ResNet-50"),
}  # fmt: skip


def encoder_display(name: str) -> str:
    """The display name of encoder ``name`` (any other name, e.g. ``--model-name``'s, as is)."""
    entry = ENCODERS.get(name)
    return entry.display if entry else name


def check_encoder_name(name: str) -> None:
    """Raise a one-line :class:`GeopegError` listing valid names if ``name`` is unknown."""
    if name not in ENCODERS:
        raise GeopegError(f"unknown encoder {name!r}; valid encoders: {', '.join(ENCODERS)}")


def make_encoder(
    name: str,
    frozen: bool | None = None,
    weights: str | None = None,
    image_size: int = 224,
    load_weights: bool = True,
    **kwargs,
) -> Encoder:
    """Build encoder ``name``. ``frozen=None`` means frozen iff pretrained. ``image_size`` is
    the ViTs' input size; ``load_weights=False`` skips the pretrained file (used when a saved
    policy's own weights will overwrite it). Extra kwargs: ``pool`` ("avg" or
    "spatial-softmax", from-scratch ResNets) and ``width`` (resnet18-slim)."""
    check_encoder_name(name)
    builder, pretrained = ENCODERS[name][:2]
    if frozen is None:
        frozen = pretrained
    if frozen and not pretrained:
        raise GeopegError(f"encoder {name!r} has no pretrained weights; freezing it makes no sense")
    if weights is not None and load_weights and not pretrained:
        loaded = ", ".join(n for n, e in ENCODERS.items() if e.pretrained)
        raise GeopegError(
            f"encoder {name!r} trains from scratch and loads no weights file, so --encoder-weights "
            f"{weights} would be ignored; drop it, or choose a pretrained encoder ({loaded})"
        )
    return builder(
        frozen=frozen, weights=weights, image_size=image_size, load_weights=load_weights, **kwargs
    )

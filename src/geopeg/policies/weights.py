"""Pretrained weight files: found without downloading, checked before they are loaded.

Lookup: an explicit path (``--encoder-weights``), then ``$GEOPEG_WEIGHTS``, then each
library's own cache (torch hub ``checkpoints/``, the Hugging Face hub cache, R3M's
``~/.r3m``). A miss is one line naming the file and where to put it.

A file that is there but wrong is one line too, naming the file, what is wrong with it and
what the encoder expects (``WeightsKind.expects``), never a traceback from safetensors or
torch. The format follows the suffix, as every loader here decides it (open_clip's and
timm's included): ``.safetensors``, or torch's own format for ``.pt``, ``.pth`` and ``.bin``
(a zip archive, or an older bare pickle). The first bytes are read before anything is
parsed, so a file of another format, a truncated one, or bytes that are no weights at all
are named as such. A state dict of another network is compared key by key with the
encoder's own: how many keys are missing (and the first few), which are unexpected, and the
first shape that differs, with both shapes.
"""

from __future__ import annotations

import json
import logging
import os
import pickle
import struct
import zipfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from torch import nn

from geopeg.errors import GeopegError

SUFFIXES = {".safetensors": "safetensors", ".pt": "torch", ".pth": "torch", ".bin": "torch"}
# What torch.load raises on a file that is not a state dict (text, another format, a torn
# download): the weights-only unpickler's KeyError/UnpicklingError, zip RuntimeError, EOF.
LOAD_ERRORS = (KeyError, RuntimeError, EOFError, OSError, ValueError, pickle.UnpicklingError)
SHOWN = 3  # keys named in a message before "and N more"
SAFETENSORS_MAX_HEADER = 100_000_000  # the largest header the safetensors library reads


@dataclass(frozen=True)
class WeightsKind:
    """What one encoder loads: its name (for messages) and, in words, the file it expects."""

    encoder: str
    expects: str

    def error(self, path: Path | str, problem: str) -> GeopegError:
        """``weights file P for encoder E: <problem>; E expects <expects>``."""
        return GeopegError(
            f"weights file {path} for encoder {self.encoder!r}: {problem}; "
            f"{self.encoder} expects {self.expects}"
        )


# --- finding the file ---------------------------------------------------------------------


def first_existing(name: str, weights: str | None, candidates: list[Path], fetch: str) -> Path:
    """The first existing weight file: explicit path, then ``candidates``; else one-line error."""
    if weights is not None:
        path = Path(weights).expanduser()
        if path.is_dir():
            raise GeopegError(
                f"weights file {path} for encoder {name!r} is a folder; give the file inside "
                f"it; {fetch}"
            )
        if not path.is_file():
            raise GeopegError(f"weights file {path} for encoder {name!r} does not exist; {fetch}")
        return path
    for path in candidates:
        if path.is_file():
            return path
    where = " or ".join(str(p) for p in candidates)
    raise GeopegError(
        f"no pretrained weights for encoder {name!r}: {fetch}; save it as {where} "
        f"(or pass --encoder-weights PATH); this machine cannot download"
    )


def geopeg_dirs() -> list[Path]:
    """geopeg's own weights folder: ``$GEOPEG_WEIGHTS``, default ``~/.cache/geopeg/weights``."""
    return [Path(os.environ.get("GEOPEG_WEIGHTS") or "~/.cache/geopeg/weights").expanduser()]


def hf_cached(repo_id: str, filenames: tuple[str, ...]) -> list[Path]:
    """Paths of ``filenames`` of a Hugging Face repo in the local hub cache (existing ones)."""
    try:
        from huggingface_hub import try_to_load_from_cache
    except ImportError:
        return []
    found = []
    for filename in filenames:
        hit = try_to_load_from_cache(repo_id, filename)
        if isinstance(hit, str):
            found.append(Path(hit))
    return found


# --- what the bytes are -------------------------------------------------------------------


def _safetensors_problem(path: Path, size: int, head: bytes) -> str | None:
    """Why a file is not a whole safetensors file (None if its header and size agree).
    Layout: an 8-byte little-endian header length, the JSON header, then the tensor bytes."""
    (length,) = struct.unpack("<Q", head[:8])
    if length > SAFETENSORS_MAX_HEADER:
        return f"not a safetensors file (its header length, {length} bytes, is beyond the format's)"
    if 8 + length > size:
        return f"truncated ({size} bytes; its header alone needs {8 + length})"
    with path.open("rb") as f:
        f.seek(8)
        try:
            header = json.loads(f.read(length))
        except (UnicodeDecodeError, json.JSONDecodeError) as err:
            return f"a corrupt safetensors file (its header is not JSON: {err})"
    ends = [v["data_offsets"][1] for k, v in header.items() if k != "__metadata__"]
    need = 8 + length + max(ends, default=0)
    if need > size:
        return f"truncated ({size} bytes; its header describes {need})"
    return None


def content_of(path: Path) -> tuple[str, str | None]:
    """(what the file's bytes are, what is wrong with them or None): ``safetensors``,
    ``torch`` (a zip archive or a bare pickle) or ``unknown``."""
    size = path.stat().st_size
    if size == 0:
        return "unknown", "empty (0 bytes)"
    with path.open("rb") as f:
        head = f.read(16)
    if head[:4] == b"PK\x03\x04":
        if not zipfile.is_zipfile(path):  # the central directory sits at the very end
            return "torch", f"truncated ({size} bytes: a torch zip archive without its end)"
        return "torch", None
    if head[:1] == b"\x80" and head[1:2] in (b"\x02", b"\x03", b"\x04", b"\x05"):
        return "torch", None  # a bare pickle (torch's format before 1.6); torch.load reads it
    if len(head) >= 9 and head[8:9] == b"{":
        return "safetensors", _safetensors_problem(path, size, head)
    looks = "text" if head.decode("utf-8", "replace").isprintable() else "bytes"
    return (
        "unknown",
        f"not weights: neither safetensors nor torch's format ({looks} {head[:12]!r}...)",
    )


def check_file(kind: WeightsKind, path: Path) -> str:
    """The file's format by its suffix (``safetensors`` or ``torch``), once its bytes are
    known to be that format, whole; else ``kind.error`` naming what they are."""
    fmt = SUFFIXES.get(path.suffix.lower())
    if fmt is None:
        raise kind.error(path, f"unknown suffix {path.suffix!r}; use one of {', '.join(SUFFIXES)}")
    try:
        found, problem = content_of(path)
    except OSError as err:
        raise kind.error(path, f"unreadable ({err.strerror or err})") from None
    if problem is not None:
        raise kind.error(path, problem)
    if found != fmt:
        new = path.stem + (".safetensors" if found == "safetensors" else ".pth")
        raise kind.error(path, f"a {found} file under a {fmt} suffix; rename it {new}")
    return fmt


def read_state(kind: WeightsKind, path: Path) -> Any:
    """The object stored in a weights file (a state dict, or a checkpoint dict around one),
    read without unpickling code (``weights_only``); every failure is ``kind.error``."""
    fmt = check_file(kind, path)
    if fmt == "safetensors":
        from safetensors import SafetensorError
        from safetensors.torch import load_file

        try:
            return load_file(str(path))
        except (SafetensorError, OSError, ValueError) as err:
            raise kind.error(path, f"an unreadable safetensors file ({_first_line(err)})") from None
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except EOFError:
        raise kind.error(path, "truncated (its pickle ends early)") from None
    except LOAD_ERRORS as err:
        if "Unsupported global" in str(err):  # weights_only refused a class: not a state dict
            why = next(ln for ln in str(err).splitlines() if "Unsupported global" in ln)
            problem = f"holds pickled objects, not only tensors ({why.strip()})"
            raise kind.error(path, problem + "; save model.state_dict() instead") from None
        raise kind.error(path, f"not a readable torch file ({_first_line(err)})") from None


def _first_line(err: BaseException) -> str:
    text = " ".join(str(err).split("\n")[0].split())[:160]
    return f"{type(err).__name__}: {text}" if text else type(err).__name__


def tensors(kind: WeightsKind, path: Path, obj: Any) -> dict[str, torch.Tensor]:
    """``obj`` as a flat state dict {name: tensor}; else ``kind.error`` saying what it holds."""
    if not isinstance(obj, Mapping):
        raise kind.error(path, f"holds a {type(obj).__name__}, not a state dict")
    bad = [k for k, v in obj.items() if not isinstance(v, torch.Tensor)]
    if bad:
        nested = ", ".join(repr(k) for k in bad[:SHOWN])
        raise kind.error(path, f"holds non-tensor entries ({nested}), not a flat state dict")
    return dict(obj)


def checkpoint_state(obj: Any) -> Any:
    """The state dict inside a training checkpoint, as open_clip's and timm's loaders take it
    out: its ``state_dict`` or ``model`` entry, without DataParallel's ``module.`` prefix."""
    for key in ("state_dict", "model"):
        if isinstance(obj, Mapping) and isinstance(obj.get(key), Mapping):
            obj = obj[key]
    if isinstance(obj, Mapping) and obj and all(str(k).startswith("module.") for k in obj):
        obj = {k.removeprefix("module."): v for k, v in obj.items()}
    return obj


# --- does it fit the network --------------------------------------------------------------


def _few(keys: list[str]) -> str:
    more = f" and {len(keys) - SHOWN} more" if len(keys) > SHOWN else ""
    return ", ".join(keys[:SHOWN]) + more


def _shape(t: torch.Tensor) -> str:
    return "(" + ", ".join(map(str, t.shape)) + ")"


def fit_problems(
    state: Mapping[str, torch.Tensor],
    expected: Mapping[str, torch.Tensor],
    resampled: tuple[str, ...] = (),
) -> list[str]:
    """What keeps ``state`` from loading into a network whose state dict is ``expected``, as
    ``load_state_dict(strict=True)`` decides it: missing keys (batch norm's
    ``num_batches_tracked`` may be: torch fills it in), unexpected keys, shapes.
    ``resampled``: keys the loader resizes (position embeddings), so any shape is fine."""
    missing = [k for k in expected if k not in state and not k.endswith("num_batches_tracked")]
    unexpected = [k for k in state if k not in expected]
    differ = [
        k for k in expected
        if k in state and k not in resampled and tuple(state[k].shape) != tuple(expected[k].shape)
    ]  # fmt: skip
    out = []
    if missing:
        out.append(f"missing {len(missing)} of the {len(expected)} keys it needs ({_few(missing)})")
    if unexpected:
        out.append(f"{len(unexpected)} unexpected keys ({_few(unexpected)})")
    if differ:
        k = differ[0]
        more = f" (and {len(differ) - 1} more shapes)" if len(differ) > 1 else ""
        out.append(
            f"shape mismatch: {k} is {_shape(state[k])} in the file, {_shape(expected[k])} "
            f"in the encoder{more}"
        )
    return out


def load_checked(
    kind: WeightsKind,
    path: Path,
    state: Mapping[str, torch.Tensor],
    net: nn.Module,
    resampled: tuple[str, ...] = (),
    prepare: Callable[[dict], dict] | None = None,
) -> None:
    """``net.load_state_dict(state)`` once :func:`fit_problems` finds nothing (else one line);
    ``prepare`` (e.g. resampling a position embedding) runs on the checked state first."""
    problems = fit_problems(state, net.state_dict(), resampled)
    if problems:
        raise kind.error(path, "; ".join(problems))
    state = dict(state)
    try:
        net.load_state_dict(prepare(state) if prepare else state)
    except Exception as err:  # noqa: BLE001 - whatever is left, as one line
        raise kind.error(path, f"does not load ({_first_line(err)})") from None


def library_load(
    kind: WeightsKind,
    path: Path,
    load: Callable[[], Any],
    expected: Callable[[], Mapping[str, torch.Tensor]],
    unwrap: Callable[[Any], Any] = lambda obj: obj,
    resampled: tuple[str, ...] = (),
) -> Any:
    """``load()``: a library reading ``path`` itself (open_clip, timm), after
    :func:`check_file`. If it fails, the file is read here to say why in one line: what it
    is, or how its keys differ from ``expected()`` (the network's own state dict, built only
    then); ``unwrap`` takes the state dict out of a checkpoint as the library would."""
    check_file(kind, path)
    try:
        return load()
    except Exception as err:  # noqa: BLE001 - explained below, in one line
        library_error = err
    state = tensors(kind, path, unwrap(read_state(kind, path)))
    quiet = logging.root.manager.disable
    logging.disable(logging.WARNING)  # the bare network's "no pretrained weights" is no news
    try:
        want = expected()
    finally:
        logging.disable(quiet)
    problems = fit_problems(state, want, resampled)
    if not problems:
        problems = [f"the library cannot load it ({_first_line(library_error)})"]
    raise kind.error(path, "; ".join(problems))


# --- each library's files -----------------------------------------------------------------


def hf_weights(
    name: str,
    weights: str | None,
    repo: str,
    files: tuple[str, ...],
    exts: tuple[str, ...],
    what: str,
) -> tuple[WeightsKind, Path]:
    """(kind, file) of a Hugging Face repo's weights: ``weights``, else ``<name>.<ext>`` in
    geopeg's folder, else ``files`` in the hub cache; never downloading. ``what`` says in
    words what the file holds (``timm's vit_base_patch16_224.mae state dict``)."""
    cands = [d / f"{name}.{ext}" for d in geopeg_dirs() for ext in exts] + hf_cached(repo, files)
    url = f"https://huggingface.co/{repo}"
    fetch = (
        f"fetch {files[0]} from {url} "
        f"(huggingface-cli download {repo} {files[0]} fills the HF cache)"
    )
    kind = WeightsKind(name, f"{what} ({files[0]}, {url})")
    return kind, first_existing(name, weights, cands, fetch)


def torchvision_weights(
    name: str, what: str, weights_enum: Any, weights: str | None
) -> tuple[WeightsKind, Path, dict[str, torch.Tensor]]:
    """(kind, file, state dict) of a torchvision weights enum: ``weights``, else the file in
    geopeg's folder or torch hub's ``checkpoints/`` under torchvision's own name for it;
    never downloading. ``what`` names the network in messages (``ResNet-50``)."""
    kind = WeightsKind(name, f"torchvision's {what} ImageNet state dict ({weights_enum.url})")
    filename = weights_enum.url.rsplit("/", 1)[-1]
    hub = Path(torch.hub.get_dir()) / "checkpoints"
    cands = [d / filename for d in geopeg_dirs()] + [hub / filename]
    path = first_existing(name, weights, cands, f"fetch {weights_enum.url}")
    return kind, path, tensors(kind, path, read_state(kind, path))


R3M_PREFIX = "module.convnet."
R3M = WeightsKind("r3m-resnet50", "R3M's r3m_50 model.pt, a dict whose 'r3m' entry is the state "
                  "dict (keys module.convnet.*; github.com/facebookresearch/r3m), or as "
                  ".safetensors that state dict alone")  # fmt: skip


def r3m_weights(weights: str | None) -> tuple[WeightsKind, Path, dict[str, torch.Tensor]]:
    """(kind, file, convnet state dict) of R3M's checkpoint (``model.pt``, its ``r3m`` entry)
    or of that state dict alone (``.safetensors``); the convnet's keys without their prefix."""
    cands = [d / "r3m_50" / "model.pt" for d in geopeg_dirs()]
    cands.append(Path("~/.r3m/r3m_50/model.pt").expanduser())
    fetch = "fetch R3M's resnet50 model.pt (github.com/facebookresearch/r3m, r3m_50)"
    path = first_existing("r3m-resnet50", weights, cands, fetch)
    ckpt = read_state(R3M, path)
    if path.suffix != ".safetensors":  # torch's format: the checkpoint dict around it
        if not isinstance(ckpt, dict) or "r3m" not in ckpt:
            held = list(ckpt)[:3] if isinstance(ckpt, dict) else type(ckpt).__name__
            raise R3M.error(path, f"not an R3M checkpoint (no 'r3m' key; it holds {held})")
        ckpt = ckpt["r3m"]
    flat = tensors(R3M, path, ckpt)
    state = {
        k.removeprefix(R3M_PREFIX): v
        for k, v in flat.items()
        if k.startswith(R3M_PREFIX) and not k.startswith(R3M_PREFIX + "fc.")
    }
    if flat and not state:  # another network's state dict: say so, not "missing every key"
        raise R3M.error(
            path, f"no key starts with {R3M_PREFIX} ({len(flat)} keys: {_few(list(flat))})"
        )
    return R3M, path, state

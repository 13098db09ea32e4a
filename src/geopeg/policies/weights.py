"""Finding pretrained weight files without downloading: an explicit path, then
``$GEOPEG_WEIGHTS``, then each library's own cache (torch hub ``checkpoints/``, the Hugging
Face hub cache, R3M's ``~/.r3m``). A miss is one line naming the file and where to put it."""

from __future__ import annotations

import os
import pickle
from pathlib import Path

import torch
from torch import nn

from geopeg.errors import GeopegError
from geopeg.paths import read_error

# What torch.load raises on a file that is not a state dict (text, another format, a torn
# download): the weights-only unpickler's KeyError/UnpicklingError, zip RuntimeError, EOF.
LOAD_ERRORS = (KeyError, RuntimeError, EOFError, OSError, pickle.UnpicklingError)


def not_weights(name: str, path: Path, err: BaseException) -> GeopegError:
    """One line for a file given as weights of encoder ``name`` that is not such a file."""
    return read_error(
        path, err, f"weights file for encoder {name!r}",
        f"pass --encoder-weights the .pth state dict of {name} as its authors publish it",
    )  # fmt: skip


def read_torch_file(name: str, path: Path) -> dict:
    """``torch.load(path, weights_only=True)`` with a one-line error for a non-weights file."""
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except LOAD_ERRORS as err:
        raise not_weights(name, path, err) from None


def load_into(net: nn.Module, state: dict, name: str, path: Path | str | None = None) -> None:
    """``net.load_state_dict(state)``; a state dict of another network is one line."""
    try:
        net.load_state_dict(state)
    except RuntimeError as err:
        where = f" from {path}" if path else ""
        first = str(err).splitlines()[0][:160]
        raise GeopegError(
            f"the weights{where} do not fit encoder {name!r} ({first}); pass "
            f"--encoder-weights the .pth state dict of {name}, not of another network"
        ) from None


def first_existing(name: str, weights: str | None, candidates: list[Path], fetch: str) -> Path:
    """The first existing weight file: explicit path, then ``candidates``; else one-line error."""
    if weights is not None:
        path = Path(weights).expanduser()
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


def torchvision_state(name: str, weights_enum, weights: str | None) -> dict:
    """A torchvision weights enum's state dict from the torch hub cache, never downloading."""
    filename = weights_enum.url.rsplit("/", 1)[-1]
    hub = Path(torch.hub.get_dir()) / "checkpoints"
    cands = [d / filename for d in geopeg_dirs()] + [hub / filename]
    path = first_existing(name, weights, cands, f"fetch {weights_enum.url}")
    try:  # the library's own loader; the file exists, so it only reads it
        return torch.hub.load_state_dict_from_url(
            weights_enum.url, model_dir=str(path.parent), file_name=path.name, weights_only=True
        )
    except LOAD_ERRORS as err:
        raise not_weights(name, path, err) from None

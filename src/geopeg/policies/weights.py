"""Finding pretrained weight files without downloading: an explicit path, then
``$GEOPEG_WEIGHTS``, then each library's own cache (torch hub ``checkpoints/``, the Hugging
Face hub cache, R3M's ``~/.r3m``). A miss is one line naming the file and where to put it."""

from __future__ import annotations

import os
from pathlib import Path

import torch

from geopeg.errors import GeopegError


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
        f"(or pass weights=PATH); this machine cannot download"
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
    # The library's own loader; the file exists, so it only reads it.
    return torch.hub.load_state_dict_from_url(
        weights_enum.url, model_dir=str(path.parent), file_name=path.name, weights_only=True
    )

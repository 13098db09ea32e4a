"""Making an interrupted file consistent: drop half-written demos, renumber, rebuild masks.

A kill at any moment leaves a file whose completed demos are intact; at worst one demo lacks
``num_samples`` (half-written) or ``total`` and the masks are one demo behind.
:func:`repair_file` fixes exactly that, in place. ``geopeg data verify --repair`` and
``geopeg collect --resume`` call it.
"""

from __future__ import annotations

import h5py
import numpy as np

from geopeg.data.layout import MASK_DTYPE, demo_index, is_valid_index
from geopeg.data.reader import scan

__all__ = ["append_mask", "repair_file", "write_masks"]


def write_masks(f: h5py.File, names: list[str], fraction: float) -> None:
    """(Re)create mask/train and mask/valid from the complete demos ``names``, in index order."""
    if "mask" in f:
        del f["mask"]
    grp = f.create_group("mask")
    valid = [n for i, n in enumerate(names) if is_valid_index(i, fraction)]
    train = [n for n in names if n not in valid]
    for key, items in (("train", train), ("valid", valid)):
        grp.create_dataset(
            key,
            data=np.array(items, dtype=MASK_DTYPE),
            maxshape=(None,),
            chunks=(256,),
            dtype=MASK_DTYPE,
        )
    grp.attrs["valid_fraction"] = fraction


def append_mask(f: h5py.File, key: str, name: str) -> None:
    """Add one demo name to ``mask/<key>``."""
    ds = f["mask"][key]
    ds.resize((ds.shape[0] + 1,))
    ds[-1] = name.encode()


def _masks_list(f: h5py.File, names: list[str]) -> bool:
    """Whether mask/train + mask/valid list exactly ``names``."""
    if "mask" not in f or not all(k in f["mask"] for k in ("train", "valid")):
        return False
    listed = [m.decode() for k in ("train", "valid") for m in f["mask"][k][:]]
    return sorted(listed, key=demo_index) == names


def repair_file(f: h5py.File) -> list[str]:
    """Drop half-written demos, renumber to demo_0..demo_{n-1}, rebuild total and masks.
    Returns one line per change (empty when the file was consistent)."""
    done, half = scan(f)
    notes = [f"dropped half-written {n}" for n in half]
    for n in half:
        del f["data"][n]
    for i, n in enumerate(done):
        if n != f"demo_{i}":
            f["data"].move(n, f"demo_{i}")
            notes.append(f"renamed {n} to demo_{i}")
    names = [f"demo_{i}" for i in range(len(done))]
    total = sum(int(f["data"][n].attrs["num_samples"]) for n in names)
    fraction = float(f["mask"].attrs.get("valid_fraction", 0.1)) if "mask" in f else 0.1
    masks_ok = _masks_list(f, names)
    if not masks_ok or notes:
        write_masks(f, names, fraction)
        notes += [] if masks_ok else ["rebuilt mask/train and mask/valid"]
    data = f["data"]
    if int(data.attrs.get("total", -1)) != total or int(data.attrs.get("num_demos", -1)) != len(
        names
    ):
        data.attrs["total"], data.attrs["num_demos"] = total, len(names)
        notes.append(f"set total={total}, num_demos={len(names)}")
    f.flush()
    return notes

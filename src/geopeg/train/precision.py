"""Where a run trains and in which precision, chosen from what the machine can do.

bf16 autocast pays only where the hardware computes in bf16: on a CPU with AMX or
AVX512-BF16 it is ~1.5-2.5x faster than fp32, on one with only AVX-512 or AVX2 oneDNN
*emulates* it and it is ~2x slower. So ``--amp auto`` (every preset's default) asks torch
which instructions this CPU has rather than assuming, and records the answer and its reason
in the run's ``config.json`` and progress line. ``--amp bf16`` / ``--amp none`` force it.
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass

import torch

from geopeg.errors import GeopegError
from geopeg.provenance import cpu_model

AMPS = ("auto", "bf16", "none")
DEVICES = ("auto", "cpu", "cuda")


@dataclass(frozen=True)
class CpuCaps:
    """What this CPU can compute natively, as torch's own dispatch sees it."""

    model: str
    cores: int
    amx: bool
    """AMX tiles (Sapphire Rapids and later): native bf16 matrix multiply."""
    avx512_bf16: bool
    """AVX512-BF16 (Cooper Lake, Zen 4 and later): native bf16 dot products."""
    avx512: bool
    avx2: bool

    @property
    def native_bf16(self) -> bool:
        return self.amx or self.avx512_bf16


def _cpu_flag(name: str) -> bool:
    fn = getattr(torch.cpu, f"_is_{name}_supported", None)
    return bool(fn()) if fn is not None else False


def cpu_caps() -> CpuCaps:
    """This machine's CPU as torch sees it (the same query oneDNN's kernel choice uses)."""
    return CpuCaps(
        model=cpu_model(),
        cores=len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
        amx=_cpu_flag("amx_tile"),
        avx512_bf16=_cpu_flag("avx512_bf16"),
        avx512=_cpu_flag("avx512"),
        avx2=_cpu_flag("avx2"),
    )


def choose_device(device: str) -> torch.device:
    """``auto`` -> cuda when torch sees a GPU, else cpu; ``cuda`` without a GPU fails."""
    if device not in DEVICES:
        raise GeopegError(f"unknown device {device!r}; valid: {', '.join(DEVICES)}")
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if device == "cuda" and not torch.cuda.is_available():
        raise GeopegError("--device cuda but torch sees no GPU; use --device cpu or auto")
    return torch.device(device)


def choose_amp(
    amp: str,
    device: torch.device,
    caps: CpuCaps | None = None,
    cuda_bf16: bool | None = None,
) -> tuple[str, str]:
    """``(precision, reason)``: ``bf16`` or ``none`` for a requested ``auto|bf16|none``.

    ``caps`` / ``cuda_bf16`` default to this machine's (tests pass fakes)."""
    if amp not in AMPS:
        raise GeopegError(f"unknown amp {amp!r}; valid: {', '.join(AMPS)}")
    if amp != "auto":
        return amp, f"--amp {amp} (forced)"
    if device.type == "cuda":
        ok = torch.cuda.is_bf16_supported() if cuda_bf16 is None else cuda_bf16
        return (
            ("bf16", "auto: this GPU computes in bf16")
            if ok
            else (
                "none",
                "auto: this GPU has no bf16; fp32",
            )
        )
    caps = cpu_caps() if caps is None else caps
    if caps.native_bf16:
        which = "AMX" if caps.amx else "AVX512-BF16"
        return "bf16", f"auto: CPU has native bf16 ({which})"
    return "none", "auto: CPU has no AMX/AVX512-BF16, bf16 would be emulated (slower); fp32"


def autocast(precision: str, device: torch.device):
    """The autocast context of a chosen precision (a disabled one for fp32)."""
    return torch.autocast(device.type, dtype=torch.bfloat16, enabled=precision == "bf16")


def machine_info() -> dict:
    """What a figure depends on: CPU model, cores, bf16-relevant flags, torch, GPU."""
    caps = cpu_caps()
    info = {
        **asdict(caps),
        "torch": torch.__version__,
        "torch_threads": torch.get_num_threads(),
        "gpu": torch.cuda.get_device_name(0) if torch.cuda.is_available() else None,
    }
    return info


def machine_line(info: dict | None = None) -> str:
    """One line for a printed header: ``CPU ... x2, AMX no, AVX512-BF16 no, ...``."""
    i = machine_info() if info is None else info

    def yn(key: str) -> str:
        return "yes" if i[key] else "no"

    gpu = f", GPU {i['gpu']}" if i.get("gpu") else ", no GPU"
    return (
        f"CPU {i['model']} x{i['cores']} (AMX {yn('amx')}, AVX512-BF16 {yn('avx512_bf16')}, "
        f"AVX-512 {yn('avx512')}, AVX2 {yn('avx2')}), torch {i['torch']}, "
        f"{i['torch_threads']} threads{gpu}"
    )

"""Mixed precision for SIRL's gradient steps: which CPUs do bf16 natively, and the autocast context.

``precision="bf16"`` runs the learners' forward and backward passes under ``torch.autocast`` with bfloat16
(the batched matmuls in bf16, the weights, the optimiser's state and the losses in fp32: fp32 master
weights); the behaviour policy (one observation per step) stays in fp32. It pays only where the hardware
multiplies bf16 natively: on a CPU, Intel's AMX (``amx_bf16``) or AVX512-BF16 (``avx512_bf16``), on a GPU,
CUDA's own bf16 support. Elsewhere bf16 is emulated: on an AMD EPYC with AVX2 alone a (3, 100, 256) x
(3, 256, 256) ``bmm`` ran at 2 GFLOP/s in bf16 against 40 in fp32 (BENCHMARKS.md), so asking for it there
is refused with a message instead of making training 10x slower.
"""

from __future__ import annotations

import contextlib
import functools
import platform
from pathlib import Path

from sirl.errors import InputError

PRECISIONS = ("fp32", "bf16")
NATIVE_BF16_FLAGS = ("amx_bf16", "avx512_bf16")  # /proc/cpuinfo flags of CPUs that multiply bf16 in hardware


@functools.cache
def cpu_flags() -> frozenset[str]:
    """The CPU's feature flags (Linux ``/proc/cpuinfo``); empty where they cannot be read."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return frozenset()
    for line in text.splitlines():
        if line.startswith(("flags", "Features")):
            return frozenset(line.split(":", 1)[1].split())
    return frozenset()


@functools.cache
def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``), or ``platform.processor()`` where that is unavailable."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def native_bf16(device: str = "cpu") -> bool:
    """Whether ``device`` multiplies bf16 in hardware (CPU: AMX or AVX512-BF16; CUDA: ``is_bf16_supported``)."""
    if str(device).startswith("cuda"):
        import torch

        return bool(torch.cuda.is_available() and torch.cuda.is_bf16_supported())
    return bool(cpu_flags() & set(NATIVE_BF16_FLAGS))


def check_precision(precision: str, device: str = "cpu") -> str:
    """``precision`` if it can be used on ``device``; an :class:`InputError` naming what is wrong otherwise."""
    if precision not in PRECISIONS:
        raise InputError(f"precision: bad value {precision!r}; allowed: {list(PRECISIONS)}")
    if precision == "bf16" and not native_bf16(device):
        where = "the GPU" if str(device).startswith("cuda") else f"this CPU ({cpu_model()})"
        raise InputError(
            f"precision 'bf16': {where} has no native bf16 (no {' or '.join(NATIVE_BF16_FLAGS)} flag), so bf16 would "
            "be emulated and several times slower than fp32; use precision 'fp32' (the default) here"
        )
    return precision


def autocast(precision: str, device_type: str = "cpu"):
    """The context of one gradient step: bf16 autocast, or nothing for fp32."""
    if precision == "fp32":
        return contextlib.nullcontext()
    import torch

    return torch.autocast(device_type=device_type, dtype=torch.bfloat16)

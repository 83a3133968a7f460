"""What the CPU offers the networks: whether bfloat16 runs natively.

bf16 autocast is faster than float32 on CPUs with AMX or AVX512_BF16, and slower where oneDNN
has to emulate it (docs/nets/notes.md).
"""

from __future__ import annotations

from pathlib import Path

#: /proc/cpuinfo flags of the instructions bf16 matrix products run on
BF16_FLAGS = ("amx_bf16", "avx512_bf16")


def native_bf16(cpuinfo: str | Path = "/proc/cpuinfo") -> bool | None:
    """True when the CPU has AMX or AVX512_BF16, False when it has neither, None when the
    flags cannot be read (not Linux)."""
    try:
        text = Path(cpuinfo).read_text()
    except OSError:
        return None
    for line in text.splitlines():
        if line.startswith("flags"):
            flags = set(line.split(":", 1)[1].split())
            return any(f in flags for f in BF16_FLAGS)
    return None


def bf16_warning(device: str) -> str | None:
    """The line to print when bf16 autocast is asked for on a CPU that emulates it, else None."""
    if device not in ("auto", "cpu"):
        return None
    if device == "auto":
        import torch

        if torch.cuda.is_available():
            return None
    if native_bf16() is False:
        return ("--bf16: this CPU has no AMX or AVX512_BF16, so bfloat16 is emulated and slower than float32 "
                "(about 2x per training step measured); drop --bf16 here")
    return None

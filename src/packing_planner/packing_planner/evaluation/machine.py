"""Which machine a result came from: CPU model, vector instruction set and the numeric libraries.

Episodes are deterministic on one machine (a unit gives the same row in a
fresh worker and after other units, with a fresh or a warm mesh cache), but
the ray-cast scan (Embree), the physics and numpy's reductions may round
differently on another CPU, and one rounding difference can change a later
placement. Every benchmark row records its machine, so that paired
differences across runs can be checked for rows from different machines.
"""
from __future__ import annotations

import functools
import platform
from importlib import metadata
from pathlib import Path

LIBRARIES = ("numpy", "pybullet", "trimesh", "embreex")  # whose arithmetic reaches a benchmark row
ISA_FLAGS = ("avx512f", "avx2", "avx", "sse4_2")  # the widest one the CPU has is recorded


def _cpu() -> tuple[str, str]:
    """(model name, widest vector instruction set) from /proc/cpuinfo; the platform's names elsewhere."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return platform.processor() or platform.machine(), "unknown"
    fields = dict(line.split(":", 1) for line in text.splitlines() if ":" in line)
    fields = {key.strip(): value.strip() for key, value in fields.items()}
    flags = set(fields.get("flags", "").split())
    isa = next((flag for flag in ISA_FLAGS if flag in flags), "unknown")
    return fields.get("model name", platform.machine()), isa


@functools.lru_cache(maxsize=1)
def machine_signature() -> str:
    """One line naming this machine's CPU, its widest vector set and the numeric libraries' versions."""
    model, isa = _cpu()
    versions = []
    for name in LIBRARIES:
        try:
            versions.append(f"{name} {metadata.version(name)}")
        except metadata.PackageNotFoundError:
            versions.append(f"{name} absent")
    return f"{model} ({isa}); " + ", ".join(versions)

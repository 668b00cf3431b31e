"""The machine a benchmark ran on, for the line it prints beside its wall times (the CPUs of
the shared machines differ: AVX-512 Intel, AVX2-only AMD)."""

from __future__ import annotations

import os
import platform
import subprocess


def cpu_name() -> str:
    """lscpu's model name and the CPU count, else what `platform` knows."""
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=5).stdout
        for line in out.splitlines():
            if line.startswith("Model name:"):
                return f"{line.split(':', 1)[1].strip()} ({os.cpu_count()} CPUs)"
    except (OSError, subprocess.SubprocessError):
        pass
    return f"{platform.processor() or platform.machine()} ({os.cpu_count()} CPUs)"

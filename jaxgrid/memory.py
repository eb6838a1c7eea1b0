"""Memory planned before anything runs: what a call will hold, against what the host has.

Every entry point that allocates in proportion to its sweep (``train``, ``run_sweep``,
``merge``, ``report``) computes the bytes it will hold before it compiles or allocates
anything, and refuses with :class:`InsufficientMemoryError` (a ``MemoryError``) naming
the bytes needed, the bytes available and what to do instead.

Available memory is the kernel's ``MemAvailable`` (``/proc/meminfo``), lowered to the
headroom of the process's cgroup where one sets a limit (containers, batch jobs);
elsewhere ``os.sysconf``'s available physical pages, or psutil's figure if psutil is
installed. Where none of these can be read, nothing is refused.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["InsufficientMemoryError", "available_bytes", "format_bytes", "require"]


class InsufficientMemoryError(MemoryError):
    """A call would need more memory than the host has available."""

    def __init__(self, message: str, needed: int, available: int) -> None:
        super().__init__(message)
        self.needed = needed
        self.available = available


def format_bytes(n: float) -> str:
    """``1536 -> '1.5 KiB'``; binary units, three significant digits."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(n) < 1024 or unit == "PiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.3g} {unit}"
        n /= 1024
    raise AssertionError  # unreachable


def _meminfo_available() -> int | None:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def _cgroup_headroom() -> int | None:
    """``memory.max - memory.current`` of this process's cgroup (v2), if it sets a limit."""
    try:
        rel = Path("/proc/self/cgroup").read_text().strip().splitlines()[0].split(":", 2)[2]
        base = Path("/sys/fs/cgroup") / rel.lstrip("/")
        limit = (base / "memory.max").read_text().strip()
        if limit == "max":
            return None
        return int(limit) - int((base / "memory.current").read_text().strip())
    except (OSError, ValueError, IndexError):
        return None


def available_bytes() -> int | None:
    """Bytes this process can still allocate without swapping, or ``None`` if unknown."""
    avail = _meminfo_available()
    if avail is None:
        try:
            avail = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (ValueError, OSError, AttributeError):
            try:
                import psutil
            except ImportError:
                return None
            avail = int(psutil.virtual_memory().available)
    headroom = _cgroup_headroom()
    return avail if headroom is None else min(avail, headroom)


def require(needed: int, what: str, instead: str) -> None:
    """Raise :class:`InsufficientMemoryError` if ``needed`` bytes exceed what is available.

    ``what`` names the call ("train() of 10^9 seeds x 1000 episodes"), ``instead`` says
    what to do instead. ``JAXGRID_MEMORY_CHECK=0`` turns the check off.
    """
    if os.environ.get("JAXGRID_MEMORY_CHECK", "1").strip() == "0":
        return
    avail = available_bytes()
    if avail is None or needed <= avail:
        return
    raise InsufficientMemoryError(
        f"{what} needs about {format_bytes(needed)} ({needed} bytes) of memory, but "
        f"{format_bytes(avail)} ({avail} bytes) are available; {instead} (or set "
        "JAXGRID_MEMORY_CHECK=0 to try anyway)",
        needed, avail)

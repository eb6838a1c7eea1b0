"""Which chunks a shard of a sweep runs, and the progress bar over chunks."""

from __future__ import annotations

from typing import Any

from jaxgrid import util
from jaxgrid.validation import check_int


def parse_shard(shard: Any) -> tuple[int, int]:
    """``(i, N)`` from ``"i/N"`` or a pair: shard ``i`` runs the chunks ``c % N == i``."""
    if isinstance(shard, str):
        try:
            i, n = (int(v) for v in shard.split("/"))
        except ValueError:
            raise ValueError(f"shard must look like 'i/N' (e.g. '0/4'), got {shard!r}") from None
    else:
        try:
            i, n = shard
        except (TypeError, ValueError):
            raise ValueError(f"shard must be a pair (i, N), got {shard!r}") from None
    n = check_int("shard count N", n, minimum=1)
    i = check_int("shard index i", i, minimum=0)
    if i >= n:
        raise ValueError(f"shard index must be in [0, {n}), got {i}/{n}")
    return i, n


def progress_bar(total: int, initial: int, progress: bool, desc: str):
    """A tqdm bar over chunks (see :func:`jaxgrid.util.progress_bar`)."""
    return util.progress_bar(total, progress, desc, unit="chunk", initial=initial)

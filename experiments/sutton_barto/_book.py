"""The gallery's shared pieces: a figure registry, the long curves table, timings, verdicts.

Every figure of the book is one function ``make(size) -> Figure`` registered with
:func:`figure` in its chapter's script (``chapter04.py``, ``chapter06.py``, ...). A
:class:`Size` says how many runs to use: the book's count scaled by ``--runs-scale``, or
a quick size for tests and notebooks. A :class:`Figure` holds the rows of
``curves.csv`` (the long format of ``docs/experiments/sutton-barto.md``: figure, measure,
series, x, mean, lo, hi, n_runs), the computed verdicts, the matplotlib figure drawn like
the book's, and what it cost (runs, environment steps, wall and compilation time).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import jax
import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # experiments/_common.py

import _common as C  # noqa: E402

from jaxgrid import stats  # noqa: E402

COLUMNS = ("figure", "measure", "series", "x", "mean", "lo", "hi", "n_runs")


# --------------------------------------------------------------------------- sizes
@dataclasses.dataclass(frozen=True)
class Size:
    """How large a figure runs: ``runs(book)`` is the book's run count times ``scale``
    (at least ``minimum``), or ``quick`` runs at quick size (tests, notebooks)."""

    scale: float = 1.0
    quick: bool = False

    def runs(self, book: int, quick: int = 16, minimum: int = 2) -> int:
        if self.quick:
            return quick
        return max(minimum, int(round(book * self.scale)))

    def pick(self, full: Any, quick: Any) -> Any:
        """``quick`` at quick size, else ``full`` (episode counts, horizons)."""
        return quick if self.quick else full


# --------------------------------------------------------------------------- the table
def series_label(**keys: Any) -> str:
    """``key=value`` pairs joined by ``,`` in the given order; floats and ints as Python's
    ``repr``, bools as ``true``/``false`` (the schema's rule)."""
    def text(v: Any) -> str:
        if isinstance(v, bool | np.bool_):
            return "true" if v else "false"
        if isinstance(v, np.integer):
            return repr(int(v))
        if isinstance(v, np.floating):
            return repr(float(v))
        return v if isinstance(v, str) else repr(v)
    return ",".join(f"{k}={text(v)}" for k, v in keys.items())


def x_text(x: Any) -> str:
    """An x value as the table writes it: integers without a point, floats by ``repr``
    after rounding to 12 significant digits (so that ``0.1 * 3`` is written ``0.3``)."""
    if isinstance(x, str):
        return x  # a label: a state's name
    if isinstance(x, int | np.integer):
        return str(int(x))
    return repr(float(f"{float(x):.12g}"))


@dataclasses.dataclass
class Curves:
    """The rows of one figure in ``curves.csv``."""

    figure: str
    rows: list[tuple] = dataclasses.field(default_factory=list)

    def exact(self, measure: str, series: str, xs: Iterable[Any], values: Iterable[float]):
        """Deterministic values: ``lo = hi = mean`` and ``n_runs = 1``."""
        for x, v in zip(xs, values, strict=True):
            v = float(v)
            self.rows.append((self.figure, measure, series, x_text(x), v, v, v, 1))

    def runs(self, measure: str, series: str, xs: Sequence[Any], per_run: Any):
        """``per_run`` ``[runs, len(xs)]``: the mean over runs and its 95% t interval."""
        per_run = np.asarray(per_run, np.float64)
        if per_run.ndim != 2 or per_run.shape[1] != len(xs):
            raise ValueError(f"per_run must be [runs, {len(xs)}], got {per_run.shape}")
        ci = stats.mean_ci(per_run, axis=0)
        n = per_run.shape[0]
        for j, x in enumerate(xs):
            self.rows.append((self.figure, measure, series, x_text(x), float(ci.estimate[j]),
                              float(ci.lo[j]), float(ci.hi[j]), n))

    def constant(self, measure: str, series: str, x: Any, value: float, n: int):
        """A point every run has the same value at (e.g. alpha = 0: no learning):
        ``lo = hi = mean`` with ``n`` runs behind it."""
        v = float(value)
        self.rows.append((self.figure, measure, series, x_text(x), v, v, v, n))

    def band(self, ax: Any, measure: str, series: str, *style: str, alpha: float = 0.2,
             **plot: Any) -> Any:
        """Draw one curve on ``ax``, its mean as a line and its 95% interval as a band of
        the line's color; returns the line."""
        sel = [r for r in self.rows if r[1] == measure and r[2] == series]
        x = [float(r[3]) for r in sel]
        line, = ax.plot(x, [r[4] for r in sel], *style, **plot)
        ax.fill_between(x, [r[5] for r in sel], [r[6] for r in sel], alpha=alpha,
                        color=line.get_color(), lw=0)
        return line

    def lookup(self, measure: str, series: str) -> tuple[np.ndarray, np.ndarray]:
        """``(x, mean)`` of one curve, for verdicts and plots."""
        sel = [r for r in self.rows if r[1] == measure and r[2] == series]
        xs = [r[3] for r in sel]
        try:
            x = np.array([float(v) for v in xs])
        except ValueError:  # labels (states' names)
            x = np.array(xs)
        return x, np.array([r[4] for r in sel])


def write_curves(path: Path, figures: Iterable[Curves]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        for c in figures:
            for row in c.rows:
                w.writerow([*row[:4], *(repr(float(v)) for v in row[4:7]), row[7]])
    return path


# --------------------------------------------------------------------------- figures
@dataclasses.dataclass
class Figure:
    """What one figure's function returns."""

    curves: Curves
    verdicts: list[dict[str, Any]]
    plot: Any  # a matplotlib Figure, or None
    runs: int  # independent runs behind the sampled curves (1: exact)
    steps: int = 0  # environment steps (or updates) computed
    units: float = 1.0  # the work, in the unit reference_timings.py times the reference
    # code in (episodes x settings for the sampled figures, 1 for an exact solve)
    notes: list[str] = dataclasses.field(default_factory=list)  # settings, choices


@dataclasses.dataclass(frozen=True)
class Spec:
    id: str
    chapter: int
    title: str
    book_runs: int
    make: Callable[[Size], Figure]


REGISTRY: dict[str, Spec] = {}


def figure(id: str, chapter: int, title: str, book_runs: int):
    """Register ``make(size) -> Figure`` as the book's figure ``id``."""
    def wrap(make: Callable[[Size], Figure]) -> Callable[[Size], Figure]:
        REGISTRY[id] = Spec(id, chapter, title, book_runs, make)
        return make
    return wrap


class CompileClock:
    """Seconds XLA spent compiling while it is open (JAX's monitoring events)."""

    EVENT = "/jax/core/compile/backend_compile_duration"

    def __init__(self) -> None:
        self.seconds = 0.0
        self._on = False
        jax.monitoring.register_event_duration_secs_listener(self._listen)

    def _listen(self, event: str, duration: float, **_: Any) -> None:
        if self._on and event == self.EVENT:
            self.seconds += duration

    def __enter__(self) -> CompileClock:
        self.seconds, self._on = 0.0, True
        return self

    def __exit__(self, *exc: Any) -> None:
        self._on = False


_CLOCK: CompileClock | None = None


def run(spec: Spec, size: Size, out: Path | None) -> tuple[Figure, dict[str, Any]]:
    """Make one figure, save its PNG under ``out`` and return it with its timing row."""
    global _CLOCK
    if _CLOCK is None:
        _CLOCK = CompileClock()
    print(f"\n=== Figure {spec.id}: {spec.title} ===")
    t0 = time.perf_counter()
    with _CLOCK as clock:
        fig = spec.make(size)
    wall = time.perf_counter() - t0
    for note in fig.notes:
        print(f"  note: {note}")
    if out is not None and fig.plot is not None:
        C.save_figure(fig.plot, out, f"figure_{spec.id.replace('.', '_')}")
    timing = {"figure": spec.id, "title": spec.title, "wall_s": round(wall, 3),
              "compile_s": round(clock.seconds, 3), "runs": fig.runs,
              "book_runs": spec.book_runs, "steps": int(fig.steps), "units": fig.units}
    print(f"  {spec.id}: {wall:.1f} s ({clock.seconds:.1f} s compiling), {fig.runs} runs, "
          f"{fig.steps:.3g} steps")
    return fig, timing


def write_timings(path: Path, rows: list[dict[str, Any]], meta: dict[str, Any]) -> Path:
    path.write_text(json.dumps({"meta": meta, "figures": rows}, indent=2) + "\n")
    return path


# --------------------------------------------------------------------------- verdicts
def verdict(claim: str, supported: bool, evidence: str, *, p: float | str = "exact",
            why: str = "") -> dict[str, Any]:
    """``VERDICT: <claim> -> SUPPORTED/NOT SUPPORTED`` (``experiments/_common.verdict``)."""
    return C.verdict(claim, bool(supported), p, evidence, why=why)


def ci_text(mean: float, lo: float, hi: float, digits: int = 2) -> str:
    return f"{mean:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def isclose_all(a: Any, b: Any, atol: float) -> tuple[bool, float]:
    """Whether ``|a - b| <= atol`` everywhere, and the largest difference."""
    d = float(np.max(np.abs(np.asarray(a, np.float64) - np.asarray(b, np.float64))))
    return bool(d <= atol) and math.isfinite(d), d

"""Glue shared by the experiment scripts: command line and notebook parameters, verdict
lines, saving figures and data.

Every script is a notebook in jupytext's percent format that also runs as a script::

    # %% tags=["parameters"]
    QUICK = False                       # a small run in seconds (or JAXGRID_QUICK=1)

    # %%
    args = C.setup("name", DESCRIPTION, seeds=1000, episodes=500, quick=QUICK,
                   quick_size={"seeds": 64, "episodes": 100})
    ...                                 # cells: train, tables, figures, verdicts
    report = C.finish(args, {"verdicts": [...], "figures": ..., ...})

As a script, ``setup`` reads ``--seeds/--episodes/--out/--quick`` and the script's own
options from the command line; in a Jupyter kernel it ignores ``sys.argv`` (the kernel's
``-f kernel.json``) and uses the defaults. Tables, figures and statistics come from the
library (``jaxgrid.report``, ``jaxgrid.stats``), so a notebook's cells call functions a
reader can reuse.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import matplotlib


def _in_kernel() -> bool:
    """Running in a Jupyter kernel (an IPython shell with a kernel), not merely a process
    that imported ipykernel or IPython."""
    ipython = sys.modules.get("IPython")
    shell = ipython.get_ipython() if ipython is not None else None
    return getattr(shell, "kernel", None) is not None


#: True inside a Jupyter kernel: figures stay open so the kernel shows them inline.
IN_NOTEBOOK = _in_kernel()

if not IN_NOTEBOOK:  # scripts write PNG files and never open windows
    matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import jaxgrid  # noqa: E402
from jaxgrid import io as jio  # noqa: E402
from jaxgrid.report import format_table  # noqa: E402

#: Significance level of every verdict.
ALPHA = 0.05

#: ``JAXGRID_QUICK=1`` runs every script at its quick size (notebooks and tests).
QUICK_ENV = "JAXGRID_QUICK"


# --------------------------------------------------------------------------- command line


def setup(
    name: str,
    description: str,
    *,
    seeds: int,
    episodes: int,
    quick: bool = False,
    quick_size: dict[str, int] | None = None,
    extra: Callable[[argparse.ArgumentParser], None] | None = None,
) -> argparse.Namespace:
    """Settings of one run: ``--seeds``, ``--episodes``, ``--out`` (default ``runs/<name>``),
    ``--quick`` and the options ``extra`` adds; creates the output folder.

    ``quick_size`` holds the quick values of any option (``{"seeds": 64, "episodes": 100}``),
    used as defaults when ``quick`` is true (the notebook's parameter cell), ``--quick`` is
    given or ``JAXGRID_QUICK=1``; options given explicitly still win. In a Jupyter kernel the
    command line is not read. Also turns on jaxgrid's compilation cache, so reruns skip most
    compilation, and starts the clock that :func:`finish` reads.
    """
    parser = argparse.ArgumentParser(prog=f"python experiments/{name}.py",
                                     description=description)
    parser.add_argument("--seeds", type=int, default=seeds,
                        help=f"independent seeds (default {seeds})")
    parser.add_argument("--episodes", type=int, default=episodes,
                        help=f"episodes per seed (default {episodes})")
    parser.add_argument("--out", type=Path, default=Path("runs") / name,
                        help=f"output folder (default runs/{name})")
    parser.add_argument("--quick", action="store_true",
                        help=f"small sizes that run in seconds ({quick_size or 'no change'}); "
                             f"also {QUICK_ENV}=1")
    if extra is not None:
        extra(parser)
    argv = [] if IN_NOTEBOOK else None
    args = parser.parse_args(argv)
    args.quick = bool(quick or args.quick or os.environ.get(QUICK_ENV, "") not in ("", "0"))
    if args.quick and quick_size:
        parser.set_defaults(**quick_size)
        args = parser.parse_args(argv, namespace=argparse.Namespace(quick=True))
    if args.seeds < 2:
        parser.error("--seeds must be at least 2 (confidence intervals need two samples), "
                     f"got {args.seeds}")
    if args.episodes < 1:
        parser.error(f"--episodes must be at least 1, got {args.episodes}")
    args.name = name
    args.out.mkdir(parents=True, exist_ok=True)
    # JAXGRID_CACHE_DIR=0 turns the on-disk cache off.
    args.compile_cache = jaxgrid.enable_compilation_cache()
    args.t0 = time.perf_counter()
    size = "quick" if args.quick else "full"
    print(f"{name}: {size} size, {args.seeds} seeds x {args.episodes} episodes; "
          f"outputs in {args.out}")
    global _SIZE_NOTE
    _SIZE_NOTE = (f"computed at quick size ({args.seeds} seeds x {args.episodes} episodes), "
                  f"a smoke run and not the finding: the documented size is {seeds} seeds x "
                  f"{episodes} episodes (python experiments/{name}.py)") if args.quick else ""
    return args


#: Printed under every verdict of a quick-size run (set by :func:`setup`), so that no
#: quick verdict reads as the experiment's finding.
_SIZE_NOTE = ""


def new_report() -> dict[str, list[Any]]:
    """Empty report for scripts whose steps append verdicts, figures and data files to it.

    The tutorial-section scripts (intro, exploration, mdp, discounting, value_function)
    pass one report through their steps; the exercise scripts assemble theirs at the end.
    """
    return {"verdicts": [], "figures": [], "data": []}


def finish(args: argparse.Namespace, report: dict[str, Any]) -> dict[str, Any]:
    """Record the script's wall time in ``report``, print it, and return ``report``."""
    report["wall_time"] = time.perf_counter() - args.t0
    print(f"\n{args.name}: done in {report['wall_time']:.1f} s; outputs in {args.out}")
    return report


# --------------------------------------------------------------------------- tables


def print_table(title: str, header: Sequence[str], rows: Sequence[Sequence[Any]]) -> None:
    """Print :func:`jaxgrid.report.format_table` with a ``=== title ===`` line and a rule."""
    print("\n" + format_table(header, rows, title=title, rule=True))


# --------------------------------------------------------------------------- verdicts


def verdict(
    claim: str,
    supported: bool,
    p: float | str,
    effect: str,
    *,
    why: str = "",
    figure: Path | None = None,
) -> dict[str, Any]:
    """Print ``VERDICT: <claim> -> SUPPORTED/NOT SUPPORTED (p=..., effect=...)`` and return it.

    ``p`` is a p-value, or a text where no test applies (exact results, no variance).
    ``why`` says what the data show when the reading needs it; ``figure`` names the figure
    that supports the verdict. Both are printed under the verdict line, and at quick size
    a ``size:`` line saying so (the verdict of a smoke run is not the finding).
    """
    word = "SUPPORTED" if supported else "NOT SUPPORTED"
    ptxt = p if isinstance(p, str) else fmt_p(p)
    print(f"\nVERDICT: {claim} -> {word} (p={ptxt}, effect={effect})")
    if why:
        print(f"  why: {why}")
    if _SIZE_NOTE:
        print(f"  size: {_SIZE_NOTE}")
    if figure is not None:
        print(f"  figure: {figure}")
    return {"claim": claim, "supported": bool(supported), "p": p, "effect": effect}


def fmt_p(p: float) -> str:
    """``0.012``, ``3.4e-12``; ``<1e-300`` where the p-value underflows to 0."""
    if not np.isfinite(p):
        return "nan"
    if p == 0:
        return "<1e-300"
    return f"{p:.2e}" if p < 1e-3 else f"{p:.3f}"


def sig(p: float) -> bool:
    """Significant at :data:`ALPHA`; a NaN p-value (a test on constant data) is not."""
    return bool(np.isfinite(p) and p < ALPHA)


# --------------------------------------------------------------------------- saving


def save_figure(fig: plt.Figure, out: Path, name: str) -> Path:
    """Save ``fig`` as ``out/name.png`` (atomically), print and return the path.

    A script closes the figure; a notebook keeps it open, so the kernel shows it under the
    cell that drew it.
    """
    path = Path(out) / f"{name}.png"
    # bbox "tight" would undo a constrained layout's spacing
    tight = "tight" if fig.get_layout_engine() is None else None
    jio.atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=110,
                                                   bbox_inches=tight))
    if not IN_NOTEBOOK:
        plt.close(fig)
    elif getattr(fig.canvas, "manager", None) is None:  # not pyplot's: shown by hand
        from IPython.display import Image, display

        display(Image(filename=str(path)))
    print(f"figure: {path}")
    return path


def save_results(out: Path, name: str, result: Any = None, /, **arrays: Any) -> list[Path]:
    """Save a :class:`jaxgrid.Result` as ``name.nc`` and derived arrays as ``name_extra.npz``.

    Without a result the arrays go to ``name.npz``. Without jaxgrid's ``io`` extra
    (xarray, h5netcdf) the result's arrays are saved with ``np.savez`` as ``name.npz``,
    so the scripts run on a minimal install. Prints and returns every file written.
    """
    out = Path(out)
    saved = []
    if result is not None:
        saved.append(_save_result(result, out, name))
    if arrays:
        path = out / (f"{name}_extra.npz" if result is not None else f"{name}.npz")
        np.savez_compressed(path, **{k: np.asarray(v) for k, v in arrays.items()})
        saved.append(path)
    for path in saved:
        print(f"data: {path}")
    return saved


def _save_result(result: Any, out: Path, name: str) -> Path:
    try:
        return Path(jio.save(result, out / f"{name}.nc"))
    except ImportError:
        pass
    arrays = {
        f.name: getattr(result, f.name)
        for f in dataclasses.fields(result)
        if isinstance(getattr(result, f.name), np.ndarray)
    }
    arrays["axes"] = np.asarray(result.axes, dtype=str)
    arrays["config"] = np.asarray(repr(result.config))
    arrays["coords"] = np.asarray(repr(result.coords))
    path = out / f"{name}.npz"
    np.savez_compressed(path, **arrays)
    print("note: jaxgrid's io extra is not installed; saved the result's arrays with np.savez")
    return path


# --------------------------------------------------------------------------- figures


def set_plot_style() -> None:
    """Figure defaults of the tutorial-section scripts: grid lines, smaller titles and legends.

    The exercise scripts keep matplotlib's defaults and set grids and font sizes per axes.
    """
    plt.rcParams.update(
        {
            "figure.dpi": 110,
            "savefig.dpi": 110,
            "font.size": 10,
            "axes.titlesize": 11,
            "axes.labelsize": 10,
            "legend.fontsize": 9,
            "axes.grid": True,
            "grid.alpha": 0.3,
        }
    )

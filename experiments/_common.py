"""Helpers shared by the experiment scripts.

Every script follows the same pattern::

    def main(argv=None) -> dict:
        args = parse_args(argv, "name", DESCRIPTION, seeds=1000, episodes=500)
        ...  # tables, figures (save_figure), verdicts (verdict), data (save_results)
        return finish(args, {"verdicts": [...], "figures": ..., ...})

so tests can call ``main([...tiny settings...])`` and inspect what it wrote. The helpers
print and return what they produce; the scripts decide what goes into their report.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy import stats as sst  # noqa: E402

import jaxgrid  # noqa: E402
from jaxgrid import io as jio  # noqa: E402
from jaxgrid.stats import compare_paired, holm, rate_test  # noqa: E402, F401  (C.holm, ...)

#: Significance level of every verdict.
ALPHA = 0.05


# --------------------------------------------------------------------------- command line


def parse_args(
    argv: Sequence[str] | None,
    name: str,
    description: str,
    *,
    seeds: int,
    episodes: int,
    extra: Callable[[argparse.ArgumentParser], None] | None = None,
) -> argparse.Namespace:
    """``--seeds``, ``--episodes`` and ``--out`` (default ``runs/<name>``); creates the folder.

    ``extra`` adds script-specific options. Also turns on jaxgrid's compilation cache, so
    reruns skip most compilation, and starts the clock that :func:`finish` reads.
    """
    parser = argparse.ArgumentParser(prog=f"python experiments/{name}.py",
                                     description=description)
    parser.add_argument("--seeds", type=int, default=seeds,
                        help=f"independent seeds (default {seeds})")
    parser.add_argument("--episodes", type=int, default=episodes,
                        help=f"episodes per seed (default {episodes})")
    parser.add_argument("--out", type=Path, default=Path("runs") / name,
                        help=f"output folder (default runs/{name})")
    if extra is not None:
        extra(parser)
    args = parser.parse_args(list(argv) if argv is not None else None)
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
    return args


def notebook_argv() -> list[str] | None:
    """``[]`` inside Jupyter (whose ``sys.argv`` belongs to the kernel), else ``None``."""
    import sys

    return [] if "ipykernel" in sys.modules else None


def new_report() -> dict[str, list[Any]]:
    """Empty report for scripts whose steps append verdicts, figures and data files to it.

    The tutorial-section scripts (intro, exploration, mdp, discounting, value_function)
    pass one report through their steps; the exercise scripts assemble theirs in ``main``.
    """
    return {"verdicts": [], "figures": [], "data": []}


def finish(args: argparse.Namespace, report: dict[str, Any]) -> dict[str, Any]:
    """Record the script's wall time in ``report``, print it, and return ``report``."""
    report["wall_time"] = time.perf_counter() - args.t0
    print(f"\n{args.name}: done in {report['wall_time']:.1f} s; outputs in {args.out}")
    return report


# --------------------------------------------------------------------------- tables


def fmt_ci(est: float, lo: float, hi: float, digits: int = 3) -> str:
    """``est [lo, hi]``; pass ``*stats.mean_ci(sample)`` for a sample's mean and 95% CI."""
    return f"{est:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def fmt_rate(k: int, n: int) -> str:
    """A proportion ``k / n`` with its Wilson 95% interval."""
    ci = sst.binomtest(int(k), int(n)).proportion_ci(0.95, method="wilson")
    return f"{k / n:.3f} [{ci.low:.3f}, {ci.high:.3f}]"


def print_table(title: str, header: Sequence[str], rows: Sequence[Sequence[Any]]) -> None:
    """Print ``=== title ===`` and a right-aligned plain-text table under it."""
    cells = [[str(c) for c in r] for r in rows]
    widths = [max(len(h), *(len(r[j]) for r in cells)) for j, h in enumerate(header)]
    print(f"\n=== {title} ===")
    print("  ".join(h.rjust(w) for h, w in zip(header, widths, strict=True)))
    print("  ".join("-" * w for w in widths))
    for r in cells:
        print("  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)))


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
    that supports the verdict. Both are printed under the verdict line.
    """
    word = "SUPPORTED" if supported else "NOT SUPPORTED"
    ptxt = p if isinstance(p, str) else fmt_p(p)
    print(f"\nVERDICT: {claim} -> {word} (p={ptxt}, effect={effect})")
    if why:
        print(f"  why: {why}")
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
    """Save ``fig`` as ``out/name.png``, close it, print and return the path."""
    path = Path(out) / f"{name}.png"
    # bbox "tight" would undo a constrained layout's spacing
    tight = "tight" if fig.get_layout_engine() is None else None
    fig.savefig(path, dpi=110, bbox_inches=tight)
    plt.close(fig)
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


def band(ax: plt.Axes, x: Any, mean: Any, lo: Any, hi: Any, label: str, **kw: Any) -> None:
    """Plot ``mean`` against ``x`` with its confidence band ``[lo, hi]`` in the same colour."""
    (line,) = ax.plot(x, mean, label=label, **kw)
    ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.25, lw=0)


def grid_heatmap(
    ax: plt.Axes,
    values: np.ndarray,
    title: str,
    *,
    fmt: str = ".3f",
    cmap: str = "viridis",
    vmin: float | None = None,
    vmax: float | None = None,
    label: str = "",
    nan_text: str = "-",
) -> None:
    """Heat map of a (rows, cols) array with every number written in and a colour bar.

    ``fmt`` is a format spec (``".3f"``, ``"+.2f"``, ``".0%"``). The text is white on dark
    cells, judged by the cell colour's luminance so any colour map works. NaN cells (a
    terminal state without a value) show ``nan_text`` instead.
    """
    values = np.asarray(values, dtype=float)
    im = ax.imshow(values, cmap=cmap, vmin=vmin, vmax=vmax)
    for (r, c), v in np.ndenumerate(values):
        if not np.isfinite(v):
            ax.text(c, r, nan_text, ha="center", va="center", fontsize=12, weight="bold")
            continue
        red, green, blue, _ = im.cmap(im.norm(v))
        dark = 0.299 * red + 0.587 * green + 0.114 * blue < 0.5
        ax.text(c, r, format(v, fmt), ha="center", va="center", fontsize=8,
                color="white" if dark else "black")
    ax.set_xticks(range(values.shape[1]))
    ax.set_yticks(range(values.shape[0]))
    ax.set_xlabel("column")
    ax.set_ylabel("row")
    ax.set_title(title, fontsize=10)
    ax.grid(False)
    ax.figure.colorbar(im, ax=ax, fraction=0.046, pad=0.04, label=label)


# --------------------------------------------------------------------------- grid policies


def next_state_table(model: Any) -> np.ndarray:
    """``next[s, a]`` of a deterministic model (raises if a transition is random)."""
    P = np.asarray(model.P)
    if not np.allclose(P.max(-1), 1.0):
        raise ValueError("greedy paths need a deterministic model")
    return P.argmax(-1)


def greedy_path_lengths(model: Any, policies: np.ndarray, start: int) -> np.ndarray:
    """Steps the greedy policy of each seed needs from ``start`` to a terminal state (-1: never).

    ``policies`` is ``[n, S]``; deterministic models only.
    """
    nxt = next_state_table(model)
    term = np.asarray(model.terminal)
    n, S = policies.shape
    s = np.full(n, start)
    steps = np.full(n, -1)
    for t in range(1, S + 1):  # a path longer than S states revisits one: it loops
        s = nxt[s, policies[np.arange(n), s]]
        done = term[s] & (steps < 0)
        steps[done] = t
    return steps


def path_cells(model: Any, policy: np.ndarray, start: int) -> list[int]:
    """States visited by one deterministic policy from ``start`` (stops at a terminal/loop)."""
    nxt = next_state_table(model)
    term = np.asarray(model.terminal)
    cells, s = [start], start
    while not term[s] and len(cells) <= len(policy):
        s = int(nxt[s, policy[s]])
        if s in cells:
            break
        cells.append(s)
    return cells


def majority_policy(policies: np.ndarray, n_actions: int) -> tuple[np.ndarray, np.ndarray]:
    """Most common greedy action per state across seeds and the fraction of seeds choosing it."""
    counts = np.stack([(policies == a).sum(0) for a in range(n_actions)], -1)
    return counts.argmax(-1), counts.max(-1) / policies.shape[0]


def plot_policy(
    ax: plt.Axes,
    env: Any,
    policies: np.ndarray,
    title: str,
    *,
    path: Sequence[int] = (),
    optimal: np.ndarray | None = None,
) -> None:
    """Majority greedy arrow per cell, coloured by the fraction of seeds agreeing.

    ``path`` cells get a black outline; ``optimal`` (``[S, A]`` bool) marks cells whose
    majority action is not optimal with a red glyph.
    """
    rows, cols = env.grid_shape
    act, frac = majority_policy(policies, env.n_actions)
    im = ax.imshow(frac.reshape(rows, cols), cmap="Greens", vmin=0, vmax=1)
    for s in range(rows * cols):
        r, c = divmod(s, cols)
        if s == env.goal_state:
            ax.text(c, r, "G", ha="center", va="center", fontsize=14, weight="bold")
            continue
        bad = optimal is not None and not optimal[s, act[s]]
        ax.text(c, r - 0.08, env.action_glyphs[act[s]], ha="center", va="center",
                fontsize=15, weight="bold", color="red" if bad else "black")
        ax.text(c, r + 0.3, f"{frac[s]:.0%}", ha="center", va="center", fontsize=7)
    for s in path:
        r, c = divmod(s, cols)
        ax.add_patch(plt.Rectangle((c - 0.5, r - 0.5), 1, 1, fill=False, lw=2, ec="black"))
    r0, c0 = divmod(env.start_state, cols)
    ax.text(c0 - 0.42, r0 - 0.3, "S", fontsize=8, color="blue", weight="bold")
    ax.set_xticks(range(cols))
    ax.set_yticks(range(rows))
    ax.set_title(title, fontsize=10)
    plt.colorbar(im, ax=ax, fraction=0.046, pad=0.04, label="seeds agreeing")

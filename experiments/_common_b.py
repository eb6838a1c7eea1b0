"""Shared helpers for the exercise experiments (q_learning_demo, windy, epsilon_decay, stochastic).

Command line, output folder, tables with confidence intervals, verdict lines, figure and
result saving, and the grid plots (majority policy arrows, value maps) they all use.
"""

from __future__ import annotations

import argparse
import importlib.util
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
from jaxgrid import stats  # noqa: E402

#: Significance level of every verdict.
ALPHA = 0.05
RUNS = Path("runs")


# --------------------------------------------------------------------------- command line


def parse_args(
    argv: Sequence[str] | None, name: str, description: str, *, seeds: int, episodes: int,
    extra: Callable[[argparse.ArgumentParser], None] | None = None,
) -> argparse.Namespace:
    """``--seeds``, ``--episodes`` and ``--out`` (default ``runs/<name>``); creates the folder.

    ``extra`` adds script-specific options to the parser.
    """
    parser = argparse.ArgumentParser(prog=f"experiments/{name}.py", description=description)
    parser.add_argument("--seeds", type=int, default=seeds, help=f"seeds (default {seeds})")
    parser.add_argument(
        "--episodes", type=int, default=episodes, help=f"episodes per seed (default {episodes})"
    )
    parser.add_argument("--out", type=Path, default=RUNS / name,
                        help=f"output folder (default runs/{name})")
    if extra is not None:
        extra(parser)
    args = parser.parse_args(list(argv) if argv is not None else None)
    if args.seeds < 2:
        parser.error("--seeds must be at least 2 (confidence intervals need two samples)")
    if args.episodes < 1:
        parser.error("--episodes must be positive")
    args.out.mkdir(parents=True, exist_ok=True)
    # Compiled loops are kept on disk (JAXGRID_CACHE_DIR=0 turns this off): reruns skip
    # most compilation.
    args.compile_cache = jaxgrid.enable_compilation_cache()
    args.t0 = time.perf_counter()
    return args


def notebook_argv() -> list[str] | None:
    """``[]`` inside Jupyter (whose ``sys.argv`` belongs to the kernel), else ``None``."""
    import sys

    return [] if "ipykernel" in sys.modules else None


def finish(args: argparse.Namespace) -> None:
    print(f"\nOutputs in {args.out}  (total {time.perf_counter() - args.t0:.1f} s)")


# --------------------------------------------------------------------------- tables


def fmt_ci(x: Any, digits: int = 3) -> str:
    """``mean [lo, hi]`` of a 1-D sample (Student-t 95% interval across seeds)."""
    m, lo, hi = stats.mean_ci(np.asarray(x, float))
    return f"{m:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def fmt_rate(k: int, n: int) -> str:
    """A proportion with its Wilson 95% interval."""
    ci = sst.binomtest(int(k), int(n)).proportion_ci(0.95, method="wilson")
    return f"{k / n:.3f} [{ci.low:.3f}, {ci.high:.3f}]"


def print_table(title: str, header: Sequence[str], rows: Sequence[Sequence[Any]]) -> None:
    cells = [[str(c) for c in r] for r in rows]
    widths = [max(len(h), *(len(r[j]) for r in cells)) for j, h in enumerate(header)]
    print(f"\n=== {title} ===")
    print("  ".join(h.rjust(w) for h, w in zip(header, widths, strict=True)))
    for r in cells:
        print("  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)))


# --------------------------------------------------------------------------- verdicts


def verdict(
    claim: str,
    supported: bool,
    p: float,
    effect: str,
    *,
    why: str = "",
    figure: Path | None = None,
) -> dict[str, Any]:
    """Print ``VERDICT: <claim> -> SUPPORTED/NOT SUPPORTED (p=..., effect=...)``."""
    word = "SUPPORTED" if supported else "NOT SUPPORTED"
    ptxt = fmt_p(p)
    print(f"\nVERDICT: {claim} -> {word} (p={ptxt}, effect={effect})")
    if why:
        print(f"  why: {why}")
    if figure is not None:
        print(f"  figure: {figure}")
    return {"claim": claim, "supported": bool(supported), "p": p, "effect": effect}


def fmt_p(p: float | None) -> str:
    """``0.012``, ``3.4e-12``; ``<1e-300`` where the p-value underflows to 0."""
    if p is None or not np.isfinite(p):
        return "nan"
    if p == 0:
        return "<1e-300"
    return f"{p:.2e}" if p < 1e-3 else f"{p:.3f}"


def rate_test(k: int, n: int, threshold: float) -> float:
    """One-sided exact binomial p-value for H0: success rate <= ``threshold``."""
    return float(sst.binomtest(int(k), int(n), threshold, alternative="greater").pvalue)


def holm(pvalues: Sequence[float]) -> list[float]:
    """Holm-Bonferroni adjusted p-values (NaN treated as 1)."""
    p = np.nan_to_num(np.asarray(pvalues, float), nan=1.0)
    order = np.argsort(p)
    adj = np.empty_like(p)
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, (len(p) - rank) * p[i])
        adj[i] = min(1.0, running)
    return adj.tolist()


def compare_paired(x: np.ndarray, y: np.ndarray) -> dict[str, float]:
    """``x`` better than ``y`` (matched by seed index): one-sided paired t and Mann-Whitney.

    Returns the mean difference with its 95% CI, the paired t p-value (one-sided,
    ``x > y``), the Welch and Mann-Whitney p-values (one-sided, unpaired), Cohen's d_z
    of the paired differences and the probability of improvement P(x > y). When every
    paired difference is zero the tests are undefined; p is reported as 1.
    """
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    d = x - y
    if np.all(d == 0):
        return {"diff": 0.0, "lo": 0.0, "hi": 0.0, "p_paired": 1.0, "p_welch": 1.0,
                "p_mw": 1.0, "dz": 0.0, "poi": 0.5, "identical": True}
    pr = stats.paired_difference(x, y, alternative="greater")
    if np.std(x) == 0 and np.std(y) == 0:
        p_welch = 0.0 if x.mean() > y.mean() else 1.0
    else:
        p_welch = float(stats.welch_t(x, y, alternative="greater").pvalue)
    mw = stats.mann_whitney(x, y, alternative="greater")
    return {
        "diff": float(pr.mean_diff), "lo": float(pr.lo), "hi": float(pr.hi),
        "p_paired": float(np.nan_to_num(pr.pvalue, nan=1.0)), "p_welch": p_welch,
        "p_mw": float(mw.pvalue), "dz": float(np.nan_to_num(pr.cohens_dz, nan=0.0)),
        "poi": float(mw.cles), "identical": False,
    }


# --------------------------------------------------------------------------- saving


def save_figure(fig: plt.Figure, out: Path, name: str) -> Path:
    path = out / f"{name}.png"
    tight = "tight" if fig.get_layout_engine() is None else None
    fig.savefig(path, dpi=110, bbox_inches=tight)
    plt.close(fig)
    print(f"figure: {path}")
    return path


def save_results(out: Path, name: str, result: Any = None, **arrays: Any) -> Path:
    """Save a :class:`jaxgrid.Result` (``jaxgrid.io.save`` when available) and extra arrays."""
    saved = None
    if result is not None and importlib.util.find_spec("jaxgrid.io") is not None:
        from jaxgrid import io

        saved = Path(io.save(result, out / f"{name}.nc") or out / f"{name}.nc")
    elif result is not None:
        arrays = {
            "returns": result.returns, "lengths": result.lengths, "q": result.q,
            "explore_counts": result.explore_counts, "states_visited": result.states_visited,
            **arrays,
        }
    if arrays:
        path = out / (f"{name}_extra.npz" if saved else f"{name}.npz")
        np.savez_compressed(path, **{k: np.asarray(v) for k, v in arrays.items()})
        saved = saved or path
    print(f"data: {saved}")
    return saved


# --------------------------------------------------------------------------- grids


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
    goal: int | None = None,
    optimal: np.ndarray | None = None,
) -> None:
    """Majority greedy arrow per cell, coloured by the fraction of seeds agreeing.

    ``path`` cells get a black outline; ``optimal`` (``[S, A]`` bool) marks cells whose
    majority action is not optimal with a red glyph.
    """
    rows, cols = env.grid_shape
    act, frac = majority_policy(policies, env.n_actions)
    goal = env.goal_state if goal is None else goal
    im = ax.imshow(frac.reshape(rows, cols), cmap="Greens", vmin=0, vmax=1)
    for s in range(rows * cols):
        r, c = divmod(s, cols)
        if s == goal:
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


def plot_values(
    ax: plt.Axes, env: Any, values: np.ndarray, title: str, *, vmin=None, vmax=None,
    fmt: str = ".3f", cmap: str = "viridis", label: str | None = None,
) -> None:
    """Heat map of one value per state with the numbers written in."""
    rows, cols = env.grid_shape
    grid = np.asarray(values, float).reshape(rows, cols)
    im = ax.imshow(grid, cmap=cmap, vmin=vmin, vmax=vmax)
    lo = np.nanmin(grid) if vmin is None else vmin
    hi = np.nanmax(grid) if vmax is None else vmax
    for r in range(rows):
        for c in range(cols):
            if not np.isfinite(grid[r, c]):
                ax.text(c, r, "G" if r * cols + c == getattr(env, "goal_state", -1) else "-",
                        ha="center", va="center", fontsize=12, weight="bold")
                continue
            shade = (grid[r, c] - lo) / (hi - lo) if hi > lo else 0.5
            dark = shade < 0.5 if cmap == "viridis" else abs(shade - 0.5) > 0.35
            ax.text(c, r, format(grid[r, c], fmt), ha="center", va="center", fontsize=8,
                    color="white" if dark else "black")
    ax.set_xticks(range(cols))
    ax.set_yticks(range(rows))
    ax.set_title(title, fontsize=10)
    plt.colorbar(im, ax=ax, fraction=0.046, pad=0.04, label=label)


def band(ax: plt.Axes, x, mean, lo, hi, label: str, **kw) -> None:
    (line,) = ax.plot(x, mean, label=label, **kw)
    ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.25, lw=0)

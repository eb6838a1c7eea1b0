"""Figures and path analysis of grid environments: value heat maps, majority greedy arrows,
greedy paths of deterministic models.

Drawn on a matplotlib ``Axes`` the caller owns (no backend is set, nothing is closed), so
the same calls serve scripts, which save the figure, and notebooks, which show it inline.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from jaxgrid.report.figures import ARROW_GLYPHS, majority_policy


def heatmap(
    ax: Any,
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
    """Heat map of a ``[rows, cols]`` array with every number written in and a colour bar.

    ``fmt`` is a format spec (``".3f"``, ``"+.2f"``, ``".0%"``). Text is white on dark cells,
    judged by the cell colour's luminance so any colour map works. NaN cells (a terminal
    state without a value) show ``nan_text``.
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


def policy_arrows(
    ax: Any,
    env: Any,
    policies: np.ndarray,
    title: str,
    *,
    path: Sequence[int] = (),
    optimal: np.ndarray | None = None,
) -> None:
    """Majority greedy arrow per cell of ``policies`` (``[seed, S]``), shaded by the fraction
    of seeds agreeing.

    ``path`` cells get a black outline; ``optimal`` (``[S, A]`` bool) marks cells whose
    majority action is not optimal with a red glyph. The goal is drawn as ``G``, the start
    marked ``S``.
    """
    from matplotlib.patches import Rectangle

    rows, cols = env.grid_shape
    act, frac = majority_policy(policies, env.n_actions)
    glyphs = [ARROW_GLYPHS.get(g, g) for g in env.action_glyphs]
    im = ax.imshow(frac.reshape(rows, cols), cmap="Greens", vmin=0, vmax=1)
    for s in range(rows * cols):
        r, c = divmod(s, cols)
        if s == env.goal_state:
            ax.text(c, r, "G", ha="center", va="center", fontsize=14, weight="bold")
            continue
        bad = optimal is not None and not optimal[s, act[s]]
        ax.text(c, r - 0.08, glyphs[act[s]], ha="center", va="center",
                fontsize=15, weight="bold", color="red" if bad else "black")
        ax.text(c, r + 0.3, f"{frac[s]:.0%}", ha="center", va="center", fontsize=7)
    for s in path:
        r, c = divmod(s, cols)
        ax.add_patch(Rectangle((c - 0.5, r - 0.5), 1, 1, fill=False, lw=2, ec="black"))
    r0, c0 = divmod(env.start_state, cols)
    ax.text(c0 - 0.42, r0 - 0.3, "S", fontsize=8, color="blue", weight="bold")
    ax.set_xticks(range(cols))
    ax.set_yticks(range(rows))
    ax.set_title(title, fontsize=10)
    ax.grid(False)
    ax.figure.colorbar(im, ax=ax, fraction=0.046, pad=0.04, label="seeds agreeing")


def next_state_table(model: Any) -> np.ndarray:
    """``next[s, a]`` of a deterministic model; raises ``ValueError`` if a transition is random."""
    P = np.asarray(model.P)
    if not np.allclose(P.max(-1), 1.0):
        raise ValueError("greedy paths need a deterministic model (every P[s, a] one-hot)")
    return P.argmax(-1)


def greedy_path_lengths(model: Any, policies: np.ndarray, start: int) -> np.ndarray:
    """Steps each seed's policy (``policies`` ``[n, S]``) takes from ``start`` to a terminal
    state, ``-1`` where it never arrives (it loops). Deterministic models only."""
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
    """States one deterministic policy (``[S]``) visits from ``start``, up to a terminal state
    or the first repeat."""
    nxt = next_state_table(model)
    term = np.asarray(model.terminal)
    cells, s = [start], start
    while not term[s] and len(cells) <= len(policy):
        s = int(nxt[s, policy[s]])
        if s in cells:
            break
        cells.append(s)
    return cells

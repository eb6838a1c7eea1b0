"""Figures of results: learning curves, final-performance intervals, greedy-policy maps.

Built with matplotlib's object API (``matplotlib.figure.Figure``), so no backend is set
or needed: a notebook shows the returned figures inline, a script saves them with
:func:`save_figure` (atomically: an interrupted save leaves no partial file).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from jaxgrid import stats
from jaxgrid.report.data import ReportData, collect
from jaxgrid.report.tables import setting_labels
from jaxgrid.util import atomic_write

ARROW_GLYPHS = {"^": "\u2191", ">": "\u2192", "v": "\u2193", "<": "\u2190"}


def _figure(**kwargs: Any):
    try:
        from matplotlib.figure import Figure
    except ImportError:
        raise ImportError("figures need matplotlib: `pip install jaxgrid[plot]`") from None
    return Figure(**kwargs)


def save_figure(fig: Any, path: str | Path, dpi: int = 120) -> Path:
    """Write ``fig`` as a PNG at ``path`` atomically; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=dpi))
    return path


def majority_policy(policies: np.ndarray, n_actions: int) -> tuple[np.ndarray, np.ndarray]:
    """Most common greedy action per state across seeds (``policies`` ``[..., seed, S]``,
    seeds on axis -2) and the fraction of seeds choosing it."""
    counts = np.stack([(policies == a).sum(-2) for a in range(n_actions)], -1)
    return majority_of_counts(counts)


def majority_of_counts(counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`majority_policy` from counts ``[..., S, A]`` of seeds per greedy action."""
    return counts.argmax(-1), counts.max(-1) / counts.sum(-1)


def band(ax: Any, x: Any, mean: Any, lo: Any, hi: Any, label: str, **kw: Any) -> Any:
    """Plot ``mean`` against ``x`` on ``ax`` with its band ``[lo, hi]`` in the same colour;
    returns the line."""
    (line,) = ax.plot(x, mean, label=label, **kw)
    ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.25, lw=0)
    return line


def optimum_line(ax: Any, value: float, *, color: Any = None, label: str | None = None,
                 **kwargs: Any) -> Any:
    """Draw the exact optimum ``value`` on ``ax`` as a dashed horizontal reference line.

    ``value`` is typically one entry of ``exact_reference(result).optimum``
    (:mod:`jaxgrid.report.reference`): the best expected return of the plotted quantity
    within ``max_steps``. ``color`` defaults to a dark grey; give the curve's colour
    (``line.get_color()``) to pair the line with its curve. Other keywords go to
    ``ax.axhline``. Returns the ``Line2D``.
    """
    value = float(value)
    if not np.isfinite(value):
        raise ValueError(f"optimum_line: value must be a finite number, got {value!r}")
    style = {"ls": "--", "lw": 1.0, "alpha": 0.9, "color": "0.25" if color is None else color}
    return ax.axhline(value, label=label, **{**style, **kwargs})


def _optima(result: Any, reference: Any) -> np.ndarray | None:
    """The optimum per setting (C order) of a reference or an array of optima."""
    if reference is None:
        return None
    if hasattr(reference, "optimum"):
        if reference.quantity != "return":
            raise ValueError(f"reference: learning_curves plots undiscounted returns, but the "
                             f"reference is of quantity={reference.quantity!r}")
        reference.check_matches(result)
        reference = reference.setting_optimum()  # per-run optima: their mean per setting
    optima = np.asarray(reference, np.float64).reshape(-1)
    n_settings = int(np.prod(result.sweep_shape))
    if optima.size != n_settings or not np.all(np.isfinite(optima)):
        raise ValueError(f"reference must be a Reference or {n_settings} finite optima, one per "
                         f"setting, got {np.asarray(reference)!r}")
    return optima


def learning_curves(result: Any, window: int | None = None, reference: Any = None):
    """Mean return per setting against episode, with 95% bands across seeds.

    ``result``: a :class:`~jaxgrid.Result`, a :class:`~jaxgrid.lazy.LazyResult` (read in
    one streamed pass) or a :class:`~jaxgrid.report.data.ReportData` with its curve.
    ``reference``: a :class:`~jaxgrid.report.reference.Reference` of the result
    (``exact_reference(result)``) or one optimum per setting; each setting's exact
    optimum is drawn as a dashed line in its curve's colour (:func:`optimum_line`).
    """
    data = collect(result, 1, window, policy=False) if not isinstance(result, ReportData) \
        else result
    if data.curve is None:
        raise ValueError("learning_curves: this ReportData has no curve (collect it with "
                         "curves=True)")
    labels = setting_labels(data)
    optima = _optima(data, reference)
    curve, window = data.curve, data.window
    fig = _figure(figsize=(7, 4.2), layout="tight")
    ax = fig.subplots()
    for i, label in enumerate(labels):
        line = band(ax, curve.episodes, curve.mean[i], curve.lo[i], curve.hi[i], label, lw=1.4)
        if optima is not None:
            optimum_line(ax, optima[i], color=line.get_color())
    if optima is not None:  # one legend entry for all the dashed lines
        runs = " (mean of the runs' own)" if getattr(reference, "per_run", False) else ""
        ax.plot([], [], color="0.25", ls="--", lw=1.0,
                label=f"exact optimum{runs} within max_steps="
                      f"{data.config.get('max_steps', '?')}")
    ax.set_xlabel("episode")
    ax.set_ylabel("return" + (f" (mean of {window} episodes)" if window > 1 else ""))
    ax.set_title(f"{data.config.get('env', '')} {data.config.get('algo', '')}: "
                 f"mean over {data.n_seeds} seeds, 95% band", fontsize=9)
    if len(labels) > 1 or optima is not None:
        ax.legend(fontsize=7, loc="best")
    return fig


def final_performance(result: Any, last: int = 100):
    """Mean final return per setting with its 95% interval, and the IQM (``result`` as in
    :func:`learning_curves`; a ``ReportData`` brings its own ``last``)."""
    data = collect(result, max(1, min(last, result.n_episodes)), curves=False, policy=False)
    labels = setting_labels(data)
    n, final = data.n_seeds, data.final
    fig = _figure(figsize=(7, 0.45 * len(labels) + 1.4), layout="tight")
    ax = fig.subplots()
    y = np.arange(len(labels))
    for i in range(len(labels)):
        m, lo, hi = stats.mean_ci(final[i]) if n >= 2 else (float(final[i].mean()),) * 3
        ax.errorbar([m], [y[i]], xerr=[[m - lo], [hi - m]], fmt="o", color="C0", capsize=4,
                    label="mean, 95% CI" if i == 0 else None)
        ax.plot([stats.iqm(final[i])], [y[i]], "x", color="C3", label="IQM" if i == 0 else None)
    ax.set_yticks(y, labels, fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel(f"final return (mean of last {data.last} episodes)")
    ax.legend(fontsize=7, loc="best")
    return fig


def policy_map(env: Any, result: Any):
    """Majority greedy action per cell of a grid environment, shaded by agreement
    (``result`` as in :func:`learning_curves`)."""
    data = collect(result, 1, curves=False) if not isinstance(result, ReportData) else result
    if data.policy_counts is None:
        raise ValueError("policy_map: this ReportData has no greedy-action counts (collect "
                         "it with policy=True)")
    rows, cols = env.grid_shape
    S = env.n_states
    labels = setting_labels(data)
    majority, share = majority_of_counts(data.policy_counts)
    A = env.n_actions
    terminal = np.asarray(env.terminal_mask(), bool)  # a changing world: its last phase's
    glyphs = [ARROW_GLYPHS.get(g, g) for g in env.action_glyphs] or [str(a) for a in range(A)]
    k = min(len(labels), 12)
    ncol = min(k, 3)
    nrow = -(-k // ncol)
    fig = _figure(figsize=(ncol * (cols * 0.45 + 0.6), nrow * (rows * 0.45 + 0.8)),
                  layout="tight")
    axes = fig.subplots(nrow, ncol, squeeze=False)
    for i in range(nrow * ncol):
        ax = axes[i // ncol][i % ncol]
        ax.axis("off")
        if i >= k:
            continue
        ax.imshow(share[i].reshape(rows, cols), cmap="Greens", vmin=0, vmax=1)
        for s in range(S):
            r, c = divmod(s, cols)
            ax.text(c, r, "\u25a0" if terminal[s] else glyphs[majority[i, s]], ha="center",
                    va="center", fontsize=10)
        ax.set_title(labels[i], fontsize=7)
    fig.suptitle("greedy action (majority over seeds; shade = agreement)", fontsize=8)
    return fig


def write_figures(result: Any, folder: str | Path, last: int = 100,
                  window: int | None = None, reference: Any = None, *,
                  progress: bool = False) -> list[Path]:
    """``learning_curves.png`` (with the exact optima of ``reference``, if given),
    ``final_performance.png`` and, for grid environments that can be rebuilt from the
    result's config, ``policy.png`` in ``folder``.

    ``result`` as in :func:`learning_curves`: a lazy result is read in one streamed pass
    for all three (``progress`` shows it); a ``ReportData`` brings its ``last`` and
    ``window``.
    """
    data = collect(result, max(1, min(last, result.n_episodes)), window, progress=progress)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written = [save_figure(learning_curves(data, reference=reference),
                           folder / "learning_curves.png"),
               save_figure(final_performance(data), folder / "final_performance.png")]
    try:
        env = data.environment()
    except ValueError:  # not rebuildable (a TabularMDP of arrays): no policy map
        env = None
    if env is not None and env.grid_shape is not None:
        written.append(save_figure(policy_map(env, data), folder / "policy.png"))
    return written

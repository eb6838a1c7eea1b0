"""Small helpers shared by the experiment scripts.

Every script follows the same pattern::

    def main(argv=None) -> dict:
        args = parse_args(argv, "name", __doc__)
        out = out_dir(args)
        ...
        return report  # {"verdicts": [...], "figures": [...], ...}

    if __name__ == "__main__":
        main()

so tests can call ``main([...tiny settings...])`` and inspect what it wrote.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import jaxgrid  # noqa: E402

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


def parse_args(
    argv: Sequence[str] | None,
    name: str,
    description: str | None,
    *,
    seeds: int | None = 1000,
    episodes: int | None = None,
    extra: Callable[[argparse.ArgumentParser], None] | None = None,
) -> argparse.Namespace:
    """``--seeds``, ``--episodes`` (where they apply) and ``--out`` (default ``runs/<name>``)."""
    parser = argparse.ArgumentParser(
        prog=f"python experiments/{name}.py",
        description=(description or "").strip().splitlines()[0] if description else None,
    )
    if seeds is not None:
        parser.add_argument(
            "--seeds", type=int, default=seeds, help=f"independent seeds (default {seeds})"
        )
    if episodes is not None:
        parser.add_argument(
            "--episodes", type=int, default=episodes, help=f"episodes per seed (default {episodes})"
        )
    parser.add_argument(
        "--out", type=Path, default=Path("runs") / name, help=f"output folder (default runs/{name})"
    )
    if extra is not None:
        extra(parser)
    args = parser.parse_args(list(argv) if argv is not None else None)
    for key in ("seeds", "episodes"):
        value = getattr(args, key, None)
        if value is not None and value < (2 if key == "seeds" else 1):
            parser.error(f"--{key} must be at least {2 if key == 'seeds' else 1}, got {value}")
    args.name = name
    # Compiled loops are kept on disk (JAXGRID_CACHE_DIR=0 turns this off): reruns skip
    # most compilation.
    args.compile_cache = jaxgrid.enable_compilation_cache()
    args.t0 = time.perf_counter()
    return args


def out_dir(args: argparse.Namespace) -> Path:
    """Create and return the output folder."""
    path = Path(args.out)
    path.mkdir(parents=True, exist_ok=True)
    return path


def new_report() -> dict[str, list[Any]]:
    return {"verdicts": [], "figures": [], "data": []}


def verdict(
    report: dict[str, list[Any]],
    claim: str,
    supported: bool,
    p: float | str,
    effect: str,
) -> str:
    """Print and record ``VERDICT: <claim> -> SUPPORTED/NOT SUPPORTED (p=..., effect=...)``."""
    p_text = p if isinstance(p, str) else fmt_p(p)
    line = (
        f"VERDICT: {claim} -> {'SUPPORTED' if supported else 'NOT SUPPORTED'} "
        f"(p={p_text}, effect={effect})"
    )
    print(line)
    report["verdicts"].append({"claim": claim, "supported": bool(supported), "line": line})
    return line


def fmt_p(p: float) -> str:
    if not np.isfinite(p):
        return "nan"
    if p == 0:
        return "<1e-300"
    return f"{p:.2e}" if p < 1e-3 else f"{p:.3f}"


def fmt_ci(est: float, lo: float, hi: float, digits: int = 4) -> str:
    return f"{est:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def holm(pvalues: Sequence[float]) -> np.ndarray:
    """Holm-Bonferroni adjusted p-values (family-wise error control)."""
    p = np.asarray(pvalues, dtype=float)
    order = np.argsort(p)
    m = len(p)
    adj = np.empty(m)
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * p[i]))
        adj[i] = running
    return adj


def table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """A right-aligned plain-text table."""
    cells = [[str(c) for c in r] for r in rows]
    widths = [max(len(h), *(len(r[j]) for r in cells)) for j, h in enumerate(header)]
    lines = ["  ".join(h.rjust(w) for h, w in zip(header, widths, strict=True))]
    lines.append("  ".join("-" * w for w in widths))
    lines += ["  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) for r in cells]
    return "\n".join(lines)


def save_figure(report: dict[str, list[Any]], fig: plt.Figure, out: Path, name: str) -> Path:
    """Save ``fig`` as ``out/name.png`` and close it."""
    path = Path(out) / f"{name}.png"
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)
    print(f"figure: {path}")
    report["figures"].append(path)
    return path


def save_result(report: dict[str, list[Any]], result: Any, path: Path) -> Path:
    """Save a :class:`jaxgrid.Result`: ``jaxgrid.io.save`` when available, else ``np.savez``."""
    path = Path(path)
    try:
        from jaxgrid import io as jio
    except ImportError:
        jio = None
    if jio is not None and hasattr(jio, "save"):
        path = path.with_suffix(".nc")
        saved = jio.save(result, path)
        saved = Path(saved) if isinstance(saved, str | Path) else path
    else:
        arrays = {
            f.name: getattr(result, f.name)
            for f in dataclasses.fields(result)
            if isinstance(getattr(result, f.name), np.ndarray)
        }
        arrays["axes"] = np.asarray(result.axes, dtype=str)
        arrays["config"] = np.asarray(repr(result.config))
        arrays["coords"] = np.asarray(repr(result.coords))
        saved = path.with_suffix(".npz")
        np.savez_compressed(saved, **arrays)
        print("note: jaxgrid.io is not available; saved the result's arrays with np.savez")
    print(f"data: {saved}")
    report["data"].append(saved)
    return saved


def save_arrays(report: dict[str, list[Any]], path: Path, **arrays: Any) -> Path:
    """Save raw arrays that are not a ``Result`` (``np.savez_compressed``)."""
    path = Path(path).with_suffix(".npz")
    np.savez_compressed(path, **{k: np.asarray(v) for k, v in arrays.items()})
    print(f"data: {path}")
    report["data"].append(path)
    return path


def finish(args: argparse.Namespace, report: dict[str, Any]) -> dict[str, Any]:
    report["wall_time"] = time.perf_counter() - args.t0
    print(f"\n{args.name}: done in {report['wall_time']:.1f} s; outputs in {args.out}")
    return report


def grid_heatmap(
    ax: plt.Axes,
    values: np.ndarray,
    title: str,
    *,
    fmt: str = "{:.3f}",
    cmap: str = "viridis",
    vmin: float | None = None,
    vmax: float | None = None,
    label: str = "",
    annotate: Sequence[Sequence[str]] | None = None,
) -> Any:
    """Heatmap of a (rows, cols) array with every cell annotated; returns the image."""
    values = np.asarray(values, dtype=float)
    im = ax.imshow(values, cmap=cmap, vmin=vmin, vmax=vmax)
    for (r, c), v in np.ndenumerate(values):
        text = annotate[r][c] if annotate is not None else fmt.format(v)
        red, green, blue, _ = im.cmap(im.norm(v))
        dark = 0.299 * red + 0.587 * green + 0.114 * blue < 0.5  # pick a readable text colour
        ax.text(c, r, text, ha="center", va="center", fontsize=8,
                color="white" if dark else "black")
    ax.set_xticks(range(values.shape[1]))
    ax.set_yticks(range(values.shape[0]))
    ax.set_xlabel("column")
    ax.set_ylabel("row")
    ax.set_title(title)
    ax.grid(False)
    cb = ax.figure.colorbar(im, ax=ax, fraction=0.046, pad=0.04)
    if label:
        cb.set_label(label)
    return im


def rc(state: int, cols: int) -> tuple[int, int]:
    return divmod(int(state), cols)


def sig(p: float, alpha: float = 0.05) -> bool:
    return bool(np.isfinite(p) and p < alpha)


def binom_ci(k: float, n: float, level: float = 0.95) -> tuple[float, float]:
    """Wilson score interval for a proportion."""
    from scipy.stats import norm

    if n == 0:
        return (math.nan, math.nan)
    z = norm.ppf(0.5 + level / 2)
    phat = k / n
    denom = 1 + z**2 / n
    centre = (phat + z**2 / (2 * n)) / denom
    half = z * math.sqrt(phat * (1 - phat) / n + z**2 / (4 * n**2)) / denom
    return (centre - half, centre + half)

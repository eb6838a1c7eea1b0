# %% [markdown]
# # Sutton & Barto, chapter 7: n-step bootstrapping
#
# Figure 7.2: n-step TD (the book's algorithm, section 7.1) on the 19-state random walk
# (-1 off the left end, +1 off the right, gamma = 1, V0 = 0, the uniform policy), the RMS
# error over the 19 states after each of the first 10 episodes, averaged over those
# episodes and over runs, against alpha, for n = 1, 2, 4, ..., 512. The book averages 100
# runs; the figure is also run at 1,000 so the bands show how much a 100-run curve can move.

# %%
from __future__ import annotations

import sys
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

HERE = Path(__file__).resolve().parent if "__file__" in globals() else Path.cwd()
sys.path.insert(0, str(HERE))

import _book as B  # noqa: E402
import _walks as W  # noqa: E402

NS = [2**k for k in range(10)]
ALPHAS = [round(0.1 * k, 1) for k in range(11)]


@B.figure("7.2", 7, "n-step TD on the 19-state random walk", book_runs=100)
def figure_7_2(size: B.Size) -> B.Figure:
    book, more = size.runs(100, quick=16), size.runs(1_000, quick=64)
    curves, steps, errors = B.Curves("7.2"), 0, {}
    live = [a for a in ALPHAS if a > 0]
    for n in NS:
        err, initial, k = W.early_error("nstep", ALPHAS, more, seed=72, n=n)
        steps += k
        errors[n] = err
        W.alpha_curve(curves, B.series_label(n=n), ALPHAS, err[:, :book], initial, book)
        W.alpha_curve(curves, B.series_label(n=n, runs=more), ALPHAS, err, initial, more)
    bests = {n: W.best(curves, B.series_label(n=n, runs=more)) for n in NS}
    n_best = min(bests, key=lambda n: bests[n][1])
    verdicts = [
        B.verdict("an intermediate n is best: the lowest error over alpha is reached by "
                  "neither n = 1 (one-step TD) nor n = 512 (Monte Carlo's extreme)",
                  n_best not in (1, 512), f"best n = {n_best} (error {bests[n_best][1]:.3f} "
                  f"at alpha = {bests[n_best][0]}); n = 1: {bests[1][1]:.3f}, n = 512: "
                  f"{bests[512][1]:.3f}"),
        B.verdict("large n with a large alpha is worst: at alpha = 1 the error grows with n "
                  "from n = 4 on", bool(np.all(np.diff([errors[n][-1].mean()
                                                        for n in NS[2:]]) > 0)),
                  "errors at alpha = 1: " + ", ".join(f"{errors[n][-1].mean():.2f}"
                                                      for n in NS)),
    ]
    fig, ax = plt.subplots(figsize=(6.5, 4.5), constrained_layout=True)
    for n in NS:
        curves.band(ax, "rms_error", B.series_label(n=n, runs=more), label=f"n={n}")
    ax.set_ylim(0.25, 0.55)
    ax.set_xlabel("alpha")
    ax.set_ylabel("Average RMS error over 19 states and first 10 episodes")
    ax.legend(fontsize=7, ncol=2)
    ax.set_title(f"Figure 7.2 ({more} runs; 95% CI bands)")
    return B.Figure(curves, verdicts, fig, runs=more, steps=steps,
                    units=len(NS) * len(live) * more * 10)


# %% tags=["parameters"]
QUICK = False

# %%
if __name__ == "__main__":
    B.run(B.REGISTRY["7.2"], B.Size(quick=QUICK), None)

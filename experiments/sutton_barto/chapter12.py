# %% [markdown]
# # Sutton & Barto, chapter 12: eligibility traces
#
# Figures 12.3 (the offline lambda-return algorithm), 12.6 (TD(lambda) with accumulating
# traces) and 12.8 (true online TD(lambda)) on the 19-state random walk (-1 off the left
# end, +1 off the right, gamma = 1, V0 = 0): the RMS error over the 19 states at the end of
# each of the first 10 episodes, averaged over those episodes and over runs, against alpha,
# for lambda in {0, 0.4, 0.8, 0.9, 0.95, 0.975, 0.99, 1}. Each lambda has its own alpha grid
# of 11 points k * d (the reference code's grids, written without float artefacts). The book
# averages 100 runs; each figure is also run at 1,000.

# %%
from __future__ import annotations

import sys
from pathlib import Path

import matplotlib.pyplot as plt

HERE = Path(__file__).resolve().parent if "__file__" in globals() else Path.cwd()
sys.path.insert(0, str(HERE))

import _book as B  # noqa: E402
import _walks as W  # noqa: E402

LAMBDAS = [0, 0.4, 0.8, 0.9, 0.95, 0.975, 0.99, 1]  # 0 and 1 as ints: the series labels
#: The alpha grid's spacing d per lambda (grid k * d, k = 0..10), per figure.
STEPS = {
    "12.3": [0.1, 0.1, 0.1, 0.1, 0.1, 0.05, 0.02, 0.01],
    "12.6": [0.1, 0.1, 0.09, 0.05, 0.03, 0.02, 0.01, 0.004],
    "12.8": [0.1, 0.1, 0.1, 0.1, 0.1, 0.08, 0.04, 0.01],
}
LEARNER = {"12.3": ("offline_lambda_return", {}),
           "12.6": ("td_lambda", {"trace": "accumulating"}),
           "12.8": ("true_online_td_lambda", {})}
TITLE = {"12.3": "the offline lambda-return algorithm", "12.6": "TD(lambda), accumulating "
         "traces", "12.8": "true online TD(lambda)"}


def grid(d: float) -> list[float]:
    return [round(k * d, 6) for k in range(11)]


def lambda_study(fid: str, size: B.Size) -> tuple[B.Curves, int, int, int]:
    book, more = size.runs(100, quick=16), size.runs(1_000, quick=64)
    learner, extra = LEARNER[fid]
    curves, steps = B.Curves(fid), 0
    for i, (lam, d) in enumerate(zip(LAMBDAS, STEPS[fid], strict=True)):
        alphas = grid(d)
        err, initial, k = W.early_error(learner, alphas, more, seed=120 + i, lam=lam, **extra)
        steps += k
        W.alpha_curve(curves, B.series_label(**{"lambda": lam}), alphas, err[:, :book],
                      initial, book)
        W.alpha_curve(curves, B.series_label(**{"lambda": lam, "runs": more}), alphas, err,
                      initial, more)
    return curves, steps, more, len(LAMBDAS) * 10 * more * 10


def plot(fid: str, curves: B.Curves, runs: int) -> plt.Figure:
    fig, ax = plt.subplots(figsize=(6.5, 4.5), constrained_layout=True)
    for lam in LAMBDAS:
        curves.band(ax, "rms_error", B.series_label(**{"lambda": lam, "runs": runs}),
                    label=f"λ={lam}")
    ax.set_ylim(0.25, 0.55)
    ax.set_xlabel("alpha")
    ax.set_ylabel("RMS error at the end of the episode\nover the first 10 episodes")
    ax.legend(fontsize=7, ncol=2)
    ax.set_title(f"Figure {fid}: {TITLE[fid]} ({runs} runs)")
    return fig


def intermediate_best(curves: B.Curves, runs: int) -> dict:
    bests = {lam: W.best(curves, B.series_label(**{"lambda": lam, "runs": runs}))
             for lam in LAMBDAS}
    lam_best = min(bests, key=lambda lam: bests[lam][1])
    return B.verdict(
        "an intermediate lambda is best (neither lambda = 0, TD(0), nor lambda = 1)",
        lam_best not in (0, 1),
        f"best lambda = {lam_best} (error {bests[lam_best][1]:.3f} at alpha = "
        f"{bests[lam_best][0]}); lambda = 0: {bests[0][1]:.3f}, lambda = 1: "
        f"{bests[1][1]:.3f}"), bests


# %% [markdown]
# ## Figures 12.3, 12.6 and 12.8

# %%
@B.figure("12.3", 12, TITLE["12.3"], book_runs=100)
def figure_12_3(size: B.Size) -> B.Figure:
    curves, steps, runs, units = lambda_study("12.3", size)
    v, _ = intermediate_best(curves, runs)
    return B.Figure(curves, [v], plot("12.3", curves, runs), runs=runs, steps=steps,
                    units=units)


@B.figure("12.6", 12, TITLE["12.6"], book_runs=100)
def figure_12_6(size: B.Size) -> B.Figure:
    curves, steps, runs, units = lambda_study("12.6", size)
    v, bests = intermediate_best(curves, runs)
    # "performs about as well as the offline lambda-return at small alpha, worse (even
    # unstable) at large alpha and lambda": the error at the grid's largest alpha for
    # lambda >= 0.9 is above that lambda's best
    x1 = {lam: W.best(curves, B.series_label(**{"lambda": lam, "runs": runs}))
          for lam in LAMBDAS}
    worse = [lam for lam in LAMBDAS[3:]
             if curves.lookup("rms_error", B.series_label(**{"lambda": lam, "runs": runs}))[1][-1]
             > x1[lam][1] * 1.05]
    v2 = B.verdict("at the largest alpha of its grid TD(lambda) degrades for every lambda "
                   ">= 0.9 (above its best by more than 5%)", len(worse) == 5,
                   f"degraded at lambda in {worse}")
    return B.Figure(curves, [v, v2], plot("12.6", curves, runs), runs=runs, steps=steps,
                    units=units)


@B.figure("12.8", 12, TITLE["12.8"], book_runs=100)
def figure_12_8(size: B.Size) -> B.Figure:
    curves, steps, runs, units = lambda_study("12.8", size)
    v, bests = intermediate_best(curves, runs)
    return B.Figure(curves, [v], plot("12.8", curves, runs), runs=runs, steps=steps,
                    units=units)


# %% tags=["parameters"]
QUICK = False

# %%
if __name__ == "__main__":
    for fid in ("12.3", "12.6", "12.8"):
        B.run(B.REGISTRY[fid], B.Size(quick=QUICK), None)

"""The Sutton & Barto gallery at quick size: ``run_all.py``'s outputs follow the schema of
``docs/experiments/sutton-barto.md``, the exact figures agree with the book's printed
numbers, and every verdict is computed.

The sampled figures are run at quick size only (the findings are the full-size run's);
these tests check the machinery and the exact references, not the quick-size verdicts.
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np
import pytest

BOOK = Path(__file__).resolve().parents[1] / "experiments" / "sutton_barto"
sys.path.insert(0, str(BOOK))

import run_all  # noqa: E402

FIGURES = ("2.2", "2.6", "2.11ex", "4.1", "4.2", "4.3", "5.2", "5.3", "5.4", "6.2ex", "6.2", "6.3",
           "6.5", "6.5ex", "6.6ex", "7.2", "8.2", "8.3", "8.4", "8.4ex", "8.8", "12.3", "12.6",
           "12.8", "13.1", "13.2")


@pytest.fixture(scope="module")
def gallery(tmp_path_factory):
    out = tmp_path_factory.mktemp("sutton_barto")
    report = run_all.main(["--quick", "--no-cache", "--out", str(out), "--figures",
                           ",".join(FIGURES)])
    with open(out / "curves.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    return out, report, rows


def curve(rows, figure, measure, series):
    sel = [r for r in rows if (r["figure"], r["measure"], r["series"]) == (figure, measure,
                                                                         series)]
    return [r["x"] for r in sel], np.array([float(r["mean"]) for r in sel]), sel


def test_curves_follow_the_schema(gallery):
    out, _, rows = gallery
    assert list(rows[0]) == ["figure", "measure", "series", "x", "mean", "lo", "hi", "n_runs"]
    assert {r["figure"] for r in rows} == set(FIGURES)
    for r in rows:
        mean, lo, hi, n = float(r["mean"]), float(r["lo"]), float(r["hi"]), int(r["n_runs"])
        assert lo <= mean <= hi and n >= 1, r
        if n == 1:
            assert lo == mean == hi, r
    # 6.3: the schema's series, measures and alpha grid, written without float artefacts
    for method in ("sarsa", "expected_sarsa", "q_learning"):
        for measure in ("interim", "asymptotic"):
            xs, _, sel = curve(rows, "6.3", measure, f"method={method}")
            assert xs == ["0.1", "0.2", "0.3", "0.4", "0.5", "0.6", "0.7", "0.8", "0.9", "1.0"]
            assert all(int(r["n_runs"]) > 1 and float(r["lo"]) < float(r["hi"]) for r in sel)
    # 2.2: the schema's series, steps 1..1000, fractions in [0, 1]
    for eps in ("0", "0.01", "0.1"):
        xs, opt, sel = curve(rows, "2.2", "optimal_action", f"epsilon={eps}")
        assert xs == [str(t) for t in range(1, 1001)] and np.all((opt >= 0) & (opt <= 1))
        assert abs(opt[0] - 0.1) < 0.1  # step 1: every arm equally likely (10 arms)
    # 4.3: the optimal values at capital 1..99, deterministic
    xs, _, sel = curve(rows, "4.3", "value", "p_h=0.4")
    assert xs == [str(c) for c in range(1, 100)] and all(r["n_runs"] == "1" for r in sel)
    # 4.2: the final policy (net cars moved, -5..5) and its value over the 441 states
    xs, policy, _ = curve(rows, "4.2", "policy", "poisson=exact")
    assert xs == [str(s) for s in range(441)] and set(policy) <= set(range(-5, 6))
    xs, value, _ = curve(rows, "4.2", "value", "poisson=exact")
    assert len(xs) == 441 and np.all(value > 0)
    # 6.2ex: episodes 0..100, the first point before any update (V0 = 0.5 everywhere)
    xs, rms, sel = curve(rows, "6.2ex", "rms_error", "method=td,alpha=0.1")
    assert xs == [str(e) for e in range(101)]
    assert abs(rms[0] - np.sqrt(np.mean((0.5 - np.arange(1, 6) / 6) ** 2))) < 1e-6
    assert sel[0]["lo"] == sel[0]["hi"]  # every run starts from the same values
    # 7.2 and 12.6: the schema's series and alpha grids (12.6's lambda = 0.8 and 1)
    for n in (1, 2, 4, 512):
        xs, _, _ = curve(rows, "7.2", "rms_error", f"n={n}")
        assert xs == ["0.0", "0.1", "0.2", "0.3", "0.4", "0.5", "0.6", "0.7", "0.8", "0.9",
                      "1.0"]
    xs, _, _ = curve(rows, "12.6", "rms_error", "lambda=0.8")
    assert xs == ["0.0", "0.09", "0.18", "0.27", "0.36", "0.45", "0.54", "0.63", "0.72",
                  "0.81", "0.9"]
    # 8.3: tenths of the second episode; without planning, episode 1 leaves exactly one
    # arrow (only the move into the goal has a nonzero value), in every run
    xs, arrows, sel = curve(rows, "8.3", "policy_states", "planning_steps=0")
    assert xs == [repr(k / 10) for k in range(11)] and arrows[0] == 1
    assert sel[0]["lo"] == sel[0]["hi"] == "1.0"
    _, far, _ = curve(rows, "8.3", "distance_from_start", "planning_steps=50")
    assert np.all((far >= 0) & (far <= 14))  # 14: the goal's own distance
    # 8.4ex: the Dyna maze's 47 free cells at quick size; 8.8: updates every S / 5
    xs, _, _ = curve(rows, "8.4ex", "updates_until_optimal", "method=dyna_q")
    assert xs == ["47"]
    xs, v, _ = curve(rows, "8.8", "start_value", "states=1000,b=1,distribution=uniform")
    assert xs[:2] == ["200", "400"] and np.all(np.isfinite(v))
    xs, _, _ = curve(rows, "12.6", "rms_error", "lambda=1")
    assert xs[0] == "0.0" and xs[1] == "0.004" and xs[-1] == "0.04" and len(xs) == 11
    # 13.1 and 13.2: the schema's (and the docs page's) series, episodes from 1, the total
    # reward -steps (at most -3: the shortest way to the goal), p(right) clipped to 0.05
    for fid, series in (("13.1", ("alpha=0.000244140625", "alpha=0.0001220703125",
                                  "alpha=6.103515625e-05")),
                        ("13.2", ("method=reinforce,alpha=0.0001220703125",
                                  "method=reinforce_baseline,alpha=0.001953125,"
                                  "alpha_w=0.015625"))):
        for s in series:
            xs, total, _ = curve(rows, fid, "total_reward", s)
            assert xs == [str(e) for e in range(1, len(xs) + 1)] and np.all(total <= -3)
            _, p, _ = curve(rows, fid, "p_right", s + ",runs=16")
            assert np.all((p >= 0.05 - 1e-7) & (p <= 0.95 + 1e-7))


def test_timings_and_verdicts_are_written(gallery):
    out, report, _ = gallery
    timings = json.loads((out / "timings.json").read_text())
    assert [t["figure"] for t in timings["figures"]] == list(FIGURES)
    assert timings["meta"]["quick"] is True and timings["meta"]["cpu"]
    for t in timings["figures"]:
        assert t["wall_s"] >= t["compile_s"] >= 0 and t["runs"] >= 1
    verdicts = json.loads((out / "verdicts.json").read_text())
    assert {v["figure"] for v in verdicts} == set(FIGURES)
    assert all(isinstance(v["supported"], bool) for v in verdicts)
    for fid in FIGURES:
        assert (out / f"figure_{fid.replace('.', '_')}.png").stat().st_size > 10_000


def test_exact_figures_agree_with_the_book(gallery):
    """Chapter 4 is exact: the book's printed numbers hold, and its verdicts say so."""
    _, report, rows = gallery
    _, v_inf, _ = curve(rows, "4.1", "value", "k=inf")
    book = [0, -14, -20, -22, -14, -18, -20, -20, -20, -20, -18, -14, -22, -20, -14, 0]
    np.testing.assert_allclose(v_inf, book, atol=0.5)
    _, v3, _ = curve(rows, "4.1", "value", "k=3")
    np.testing.assert_allclose(v3[:4], [0.0, -2.4375, -2.9375, -3.0], atol=1e-12)
    _, v_star, _ = curve(rows, "4.3", "value", "p_h=0.4")
    assert abs(v_star[49] - 0.4) < 1e-12  # capital 50: bet everything once
    assert np.all(np.diff(v_star) > 0)  # more capital is always better
    # 5.2: the exact optimal policy is the book's Figure 5.2 (its verdict), and 5.3's
    # exact value of the Example 5.4 state is the book's to 4 decimals
    _, mse, _ = curve(rows, "5.3", "mse_exact", "method=weighted")
    assert np.all(np.isfinite(mse)) and mse[-1] < mse[0]
    # 13.1: the exact value of the start state against p, and its optimum (the book's
    # dashed line, v* ~ -11.6 at p ~ 0.59): -(6 + 4 sqrt 2) at 2 - sqrt 2
    ps, v, _ = curve(rows, "13.1", "start_value", "exact=true")
    p = np.array([float(x) for x in ps])
    np.testing.assert_allclose(v, (2 * p - 4) / (p * (1 - p)), rtol=1e-12)
    assert ps[58] == "0.59" and np.argmax(v) == 58 and -11.66 < v.max() < -11.65
    for v in report["verdicts"]:
        if v["figure"].startswith("4.") or v["figure"] == "5.2" or "exact value" in v["claim"]:
            assert v["supported"], v


def test_the_gallery_page_shows_the_committed_full_run():
    """The docs page's verdict and timing tables are those generated from the full run's
    files committed beside it (so its numbers cannot drift from the data)."""
    import tables

    page = (BOOK.parents[1] / "docs" / "sutton-barto.md").read_text()
    shown = page[page.index(tables.BEGIN):page.index(tables.END) + len(tables.END)]
    assert shown == tables.tables(BOOK.parents[1] / "docs" / "sutton-barto")
    verdicts = json.loads((BOOK.parents[1] / "docs" / "sutton-barto" /
                           "verdicts.json").read_text())
    assert {v["figure"] for v in verdicts} <= set(run_all.load())


def test_the_chapter_pages_are_generated_from_the_kept_run():
    """Each chapter page is chapters.py's output for the kept run (its figures, verdicts,
    timings, and the gallery page's settings by chapter), shows every figure of its
    chapter and the figure's committed PNG, and the gallery page lists every page."""
    import chapters

    kept = BOOK.parents[1] / "docs" / "sutton-barto"
    page = (kept.parent / "sutton-barto.md").read_text()
    timings = json.loads((kept / "timings.json").read_text())["figures"]
    assert chapters.chapters(kept) == sorted(chapters.TITLES)
    for chapter in chapters.chapters(kept):
        text = (kept / chapters.page_name(chapter)).read_text()
        assert text == chapters.chapter_page(chapter, kept, page), chapter
        assert f"sutton-barto/{chapters.page_name(chapter)[:-3]}" in page
        for t in timings:
            if chapters.chapter_of(t["figure"]) == chapter:
                png = f"figures/figure_{t['figure'].replace('.', '_')}.png"
                assert f"]({png})" in text and (kept / png).exists(), t["figure"]
    assert chapters.settings_by_chapter(page)[6][0].startswith("* **6.3**")


def test_bad_arguments_fail_before_running(capsys):
    with pytest.raises(SystemExit):
        run_all.main(["--figures", "4.3,9.9", "--out", "unused"])
    assert "unknown figure(s) 9.9" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        run_all.main(["--runs-scale", "0", "--out", "unused"])
    assert not Path("unused").exists()

"""Tests for jaxgrid.stats.summary against NumPy and SciPy."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("scipy")
import scipy.stats as sst  # noqa: E402

from jaxgrid import stats  # noqa: E402


def test_summarize():
    x = np.random.default_rng(9).normal(size=(3, 21))
    s = stats.summarize(x)
    assert s["n"] == 21
    np.testing.assert_allclose(s["std"], x.std(-1, ddof=1))
    np.testing.assert_allclose(s["sem"], sst.sem(x, axis=-1))
    m, lo, hi = stats.mean_ci(x)
    np.testing.assert_allclose((s["mean"], s["ci_lo"], s["ci_hi"]), (m, lo, hi))
    np.testing.assert_allclose(s["median"], np.median(x, -1))
    np.testing.assert_allclose(s["iqm"], sst.trim_mean(x, 0.25, axis=-1))
    one = stats.summarize(x[0])
    assert isinstance(one["mean"], np.floating)

"""The random walk environment, the error weightings and PredictionResult's API."""

from __future__ import annotations

import functools

import numpy as np
import pytest

import jaxgrid
from jaxgrid import solvers
from jaxgrid.prediction import policies


@pytest.mark.parametrize("n,left,start", [(5, 0.0, 3), (19, -1.0, 10), (1, 0.0, 1), (4, 0.0, 2)])
def test_random_walk_model_gives_the_books_values(n, left, start):
    env = jaxgrid.make("random_walk", n=n)
    assert (env.n_states, env.n_actions, env.start_state) == (n + 2, 2, start)
    model = env.model(env.make_params(left_reward=left))
    pi = np.full((n + 2, 2), 0.5)
    V = solvers.policy_evaluation(model.P, model.R, model.terminal, pi, 1.0)
    i = np.arange(n + 2)
    want = i / (n + 1) if left == 0 else 2 * i / (n + 1) - 1  # Example 6.2; Figure 7.2
    want[[0, -1]] = 0.0
    np.testing.assert_allclose(V, want, atol=1e-12)
    # the sampler agrees with the model on every state and action
    s, a = np.meshgrid(np.arange(n + 2), np.arange(2), indexing="ij")
    p = env.make_params(left_reward=left)
    s2, _ = env.transition(s, a, (), p)
    r = env.reward(s, a, s2, 0, p)
    P = np.zeros((n + 2, 2, n + 2))
    P[s, a, np.asarray(s2)] = 1.0
    np.testing.assert_array_equal(P, model.P)
    np.testing.assert_allclose(np.asarray(r), model.R)


def test_registered_and_rebuilt_from_its_record():
    env = jaxgrid.make("random_walk", n=19)
    assert isinstance(env, jaxgrid.envs.RandomWalk) and repr(env) == "RandomWalk(n=19)"
    again = jaxgrid.envs.env_from_config({"env_name": "random_walk",
                                          "env_args": env.init_args()})
    assert again == env


def test_on_policy_distribution_of_the_walk():
    env = jaxgrid.make("random_walk")
    m = env.model()
    mu = policies.on_policy_distribution(m.P, np.full((7, 2), 0.5), m.terminal, m.start_probs)
    np.testing.assert_allclose(mu, np.r_[0, 1, 2, 3, 2, 1, 0] / 9)  # visits per episode


@functools.cache
def result(weighting="on_policy"):
    return jaxgrid.predict("random_walk", "td0", alpha=[0.1, 0.3], gamma=[1.0, 0.9],
                           v_init=0.5, n_episodes=8, n_runs=50, weighting=weighting,
                           states=[3])


def test_error_weightings():
    r = result()
    v = np.arange(7) / 6
    mu = np.r_[0, 1, 2, 3, 2, 1, 0] / 9
    np.testing.assert_allclose(r.rms[0, 0, :, 0], np.sqrt((mu * (0.5 - v) ** 2).sum()),
                               rtol=1e-6)
    # the error recorded is that of the values recorded, under the weighting
    final = np.sqrt((mu * (r.values[0, 0] - r.v_true[0, 0]) ** 2).sum(-1))
    np.testing.assert_allclose(r.rms[0, 0, :, -1], final, rtol=1e-5)
    w = np.r_[0, 0, 0, 1.0, 0, 0, 0]
    only_c = jaxgrid.predict("random_walk", "td0", alpha=[0.1, 0.3], gamma=[1.0, 0.9],
                             v_init=0.5, n_episodes=8, n_runs=50, weighting=w, states=[3])
    c_true = only_c.v_true[:, :, None, None, 3]
    np.testing.assert_allclose(only_c.rms, np.abs(only_c.named[..., 0] - c_true), atol=1e-6)
    assert r.v_true.shape == (2, 2, 7) and r.v_true[0, 1, 3] < 0.5  # discounted


def test_selection_summary_and_xarray():
    r = result()
    assert r.dims == ("alpha", "gamma", "run", "episode") and r.rms.shape == (2, 2, 50, 9)
    sub = r.sel(alpha=0.3)
    np.testing.assert_array_equal(sub.rms, r.rms[1])
    assert sub.dims == ("gamma", "run", "episode") and sub.config["alpha"] == 0.3
    np.testing.assert_array_equal(r.isel(gamma=[1]).values, r.values[:, [1]])
    with pytest.raises(ValueError, match="not a sweep axis"):
        r.sel(lam=0.5)
    text = r.summary()
    assert text.count("\n") == 1 + 4 and "area (ep 1-8)" in text
    ci = r.area_ci()
    assert ci.estimate.shape == (2, 2) and (ci.lo < ci.estimate).all()
    np.testing.assert_allclose(ci.estimate, r.rms[..., 1:].mean(axis=(-1, -2)), rtol=1e-6)
    ds = r.to_xarray()
    assert ds["rms"].dims == ("alpha", "gamma", "run", "episode")
    np.testing.assert_array_equal(ds["rms"].sel(alpha=0.1, gamma=1.0).values, r.rms[0, 0])


def test_the_api_page_documents_every_public_name():
    import jaxgrid.prediction
    from tests.test_docs_api import API, documented

    page = (API / "prediction.rst").read_text()
    assert ".. automodule:: jaxgrid.prediction\n" in page
    assert not set(jaxgrid.prediction.__all__) - documented(page)


def test_state_dependent_and_deterministic_policies():
    right = np.array([0, 1, 1, 1, 1, 1, 0])  # actions [S]: always right
    left_in_a = np.tile([0.0, 1.0], (7, 1))
    left_in_a[1] = [1.0, 0.0]  # probabilities [S, A]: right everywhere but left in A
    r = jaxgrid.predict("random_walk", "td0", policy=[right, left_in_a], alpha=1.0,
                        n_episodes=4, n_runs=5, states=[1, 2, 3, 4, 5])
    assert (r.steps[0] == 4 * 3).all() and (r.steps[1] == 4 * 3).all()  # C, D, E, off
    np.testing.assert_array_equal(r.named[0, :, -1], np.tile([0, 0, 1, 1, 1], (5, 1)))
    np.testing.assert_allclose(r.v_true[:, 1:-1], [[1, 1, 1, 1, 1], [0, 1, 1, 1, 1]])
    # A and B are never visited: their errors are 1 and 1, or 0 and 1
    np.testing.assert_allclose(r.rms[:, :, -1], [[np.sqrt(2 / 5)] * 5, [np.sqrt(1 / 5)] * 5],
                               rtol=1e-6)

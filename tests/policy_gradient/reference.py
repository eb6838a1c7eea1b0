"""A one-agent NumPy REINFORCE (with or without a baseline) written from the book's boxes
(Sutton & Barto 2018, Secs. 13.3 and 13.4) and the corridor code of its reference
implementation (the clip, the in-place update), independent of jaxgrid.policy_gradient's
code: plain loops over one run in float64, on a deterministic environment's
``outcomes``.

Its uniforms are those jaxgrid's run draws for its actions (:func:`agent_uniforms`), so
the two agree episode for episode up to float rounding."""

from __future__ import annotations

import numpy as np

from jaxgrid import rng


def agent_uniforms(seed: int, run: int, n: int) -> np.ndarray:
    """The uniforms of stream ``rng.AGENT`` at the run's steps ``0 .. n - 1``."""
    key = rng.lane_keys(seed, np.asarray([run]))[0]
    t = np.arange(n, dtype=np.uint32)
    word = rng.random_word(np.full(n, key[0]), np.full(n, key[1]), t, rng.AGENT)
    return np.asarray(rng.uniform24(word), np.float64)


def pmf(x_s: np.ndarray, theta: np.ndarray, clip: float) -> np.ndarray:
    h = x_s @ theta
    e = np.exp(h - h.max())
    p = e / e.sum()
    i = int(np.argmin(p))
    if clip > 0 and p[i] < clip:  # never deterministic: the reference code's rule
        p[:] = 1.0 - clip
        p[i] = clip
    return p


def reinforce_run(env, x: np.ndarray, theta0, clip: float, u: np.ndarray, n_episodes: int,
                  alpha: float, gamma: float = 1.0, alpha_w: float | None = None,
                  x_v: np.ndarray | None = None, max_steps: int = 10_000):
    """``(totals, lengths, theta, w)`` of ``n_episodes`` episodes; ``alpha_w`` set: with a
    baseline ``w^T x_v(s)`` (``x_v`` default ones)."""
    params = env.default_params()
    theta = np.asarray(theta0, np.float64).copy()
    x_v = np.ones((env.n_states, 1)) if x_v is None else np.asarray(x_v, np.float64)
    w = np.zeros(x_v.shape[1])
    totals, lengths = [], []
    t = 0
    for _ in range(n_episodes):
        s, states, actions, rewards = env.start_state, [], [], []
        while not env.terminal_mask()[s] and len(actions) < max_steps:
            p = pmf(x[s], theta, clip)
            a = int(np.sum(u[t] >= np.cumsum(p)[:-1]))
            t += 1
            (prob, s2, r), = env.outcomes(s, a, params)
            states.append(s)
            actions.append(a)
            rewards.append(r)
            s = s2
        G, returns = 0.0, []
        for r in reversed(rewards):
            G = r + gamma * G
            returns.append(G)
        returns.reverse()
        for k, (s, a, G) in enumerate(zip(states, actions, returns, strict=True)):
            delta = G
            if alpha_w is not None:
                delta = G - w @ x_v[s]
                w = w + alpha_w * delta * x_v[s]
            p = pmf(x[s], theta, clip)
            theta = theta + alpha * gamma**k * delta * (x[s, a] - p @ x[s])
        totals.append(sum(rewards))
        lengths.append(len(rewards))
    return np.asarray(totals), np.asarray(lengths), theta, w

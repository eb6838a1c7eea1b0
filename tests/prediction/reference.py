"""One-agent NumPy references of the value learners, written from Sutton & Barto (2018)
independently of jaxgrid.prediction, and the random walk's episodes of a run.

Each reference takes a list of episodes ``(states, rewards, terminated)`` (``states``
``S_0 .. S_T``, ``rewards`` ``R_1 .. R_T``) and returns the values ``[S]`` after each
episode (float64). :func:`library_walk` replays the episodes the library plays for a run
(its random words from :mod:`jaxgrid.rng`); :func:`numpy_walk` draws independent ones.
"""

from __future__ import annotations

import numpy as np

from jaxgrid import rng

Ep = tuple[list[int], list[float], bool]


def _walk(n: int, left: float, right: float, go_right, max_steps: int) -> Ep:
    s, states, rewards = (n + 1) // 2, [(n + 1) // 2], []
    while len(rewards) < max_steps:
        s += 1 if go_right(len(rewards), s) else -1
        rewards.append(left if s == 0 else right if s == n + 1 else 0.0)
        states.append(s)
        if s in (0, n + 1):
            return states, rewards, True
    return states, rewards, False


def library_walk(seed: int, run: int, n_episodes: int, n: int = 5, p_left: float = 0.5,
                 left: float = 0.0, right: float = 1.0, max_steps: int = 1000) -> list[Ep]:
    """The random walk episodes run ``run`` plays in ``jaxgrid.predict``: its action at
    its ``t``-th step is right when the uniform of stream AGENT at ``t`` is at least
    ``p_left`` (as float32), the inversion the loop does."""
    key = rng.lane_keys(seed, np.asarray([run]))[0]
    words = np.asarray(rng.random_word(np.full(20_000, key[0], np.uint32),
                                       np.full(20_000, key[1], np.uint32),
                                       np.arange(20_000, dtype=np.uint32), rng.AGENT))
    u = (words >> 8).astype(np.float32) * np.float32(2.0**-24)
    t0, out = 0, []
    for _ in range(n_episodes):
        ep = _walk(n, left, right, lambda i, s, t0=t0: u[t0 + i] >= np.float32(p_left),
                   max_steps)
        t0 += len(ep[1])
        out.append(ep)
    return out


def numpy_walk(gen: np.random.Generator, n_episodes: int, n: int = 5, left: float = 0.0,
               right: float = 1.0) -> list[Ep]:
    """Independent uniform-policy random walk episodes."""
    return [_walk(n, left, right, lambda i, s: gen.random() < 0.5, 10**6)
            for _ in range(n_episodes)]


def _boot(V, states, terminated, k):
    """V(S_k), 0 at the terminal end."""
    return 0.0 if terminated and k == len(states) - 1 else V[states[k]]


def td0(eps: list[Ep], S: int, alpha: float, gamma: float, v0: float) -> np.ndarray:
    V, out = np.full(S, v0), []
    for states, rewards, term in eps:
        for t, r in enumerate(rewards):
            V[states[t]] += alpha * (r + gamma * _boot(V, states, term, t + 1) - V[states[t]])
        out.append(V.copy())
    return np.asarray(out)


def nstep(eps: list[Ep], S: int, alpha: float, gamma: float, v0: float, n: int) -> np.ndarray:
    """The book's algorithm 7.1, time step by time step."""
    V, out = np.full(S, v0), []
    for states, rewards, term in eps:
        T = len(rewards)
        for t in range(T + n - 1):
            tau = t - n + 1
            if tau < 0:
                continue
            if tau >= T:
                break
            h = min(tau + n, T)
            G = sum(gamma ** (i - tau - 1) * rewards[i - 1] for i in range(tau + 1, h + 1))
            if h < T or not term:
                G += gamma ** (h - tau) * V[states[h]]
            V[states[tau]] += alpha * (G - V[states[tau]])
        out.append(V.copy())
    return np.asarray(out)


def returns(rewards: list[float], gamma: float) -> list[float]:
    g, out = 0.0, []
    for r in reversed(rewards):
        g = r + gamma * g
        out.append(g)
    return out[::-1]


def mc(eps: list[Ep], S: int, alpha: float, gamma: float, v0: float,
       first_visit: bool = False) -> np.ndarray:
    V, out = np.full(S, v0), []
    for states, rewards, _ in eps:
        seen = set()
        for t, g in enumerate(returns(rewards, gamma)):
            if not (first_visit and states[t] in seen):
                V[states[t]] += alpha * (g - V[states[t]])
            seen.add(states[t])
        out.append(V.copy())
    return np.asarray(out)


def td_lambda(eps: list[Ep], S: int, alpha: float, gamma: float, v0: float, lam: float,
              trace: str) -> np.ndarray:
    V, out = np.full(S, v0), []
    for states, rewards, term in eps:
        z = np.zeros(S)
        for t, r in enumerate(rewards):
            s = states[t]
            delta = r + gamma * _boot(V, states, term, t + 1) - V[s]
            old = z[s]
            z *= gamma * lam
            if trace == "accumulating":
                z[s] += 1.0
            elif trace == "replacing":
                z[s] = 1.0
            else:
                z[s] += 1.0 - alpha * gamma * lam * old
            V += alpha * delta * z
        out.append(V.copy())
    return np.asarray(out)


def lambda_return(rewards, states, term, V_at, t: int, h: int, gamma: float, lam: float):
    """The truncated lambda-return G^lambda_{t:h} (eq. 12.9); ``V_at(k)`` the values that
    bootstrap S_k."""
    def G(n: int) -> float:  # G_{t:t+n}
        g = sum(gamma ** i * rewards[t + i] for i in range(n))
        k = t + n
        end = term and k == len(rewards)
        return g + (0.0 if end else gamma ** n * V_at(k)[states[k]])
    total = sum((1 - lam) * lam ** (n - 1) * G(n) for n in range(1, h - t))
    return total + lam ** (h - t - 1) * G(h - t)


def offline_lambda(eps: list[Ep], S: int, alpha: float, gamma: float, v0: float,
                   lam: float) -> np.ndarray:
    V, out = np.full(S, v0), []
    for states, rewards, term in eps:
        W = V.copy()
        T = len(rewards)
        targets = [lambda_return(rewards, states, term, lambda k, W=W: W, t, T, gamma, lam)
                   for t in range(T)]
        for t in range(T):
            V[states[t]] += alpha * (targets[t] - V[states[t]])
        out.append(V.copy())
    return np.asarray(out)


def online_lambda(eps: list[Ep], S: int, alpha: float, gamma: float, v0: float,
                  lam: float) -> np.ndarray:
    """The online lambda-return algorithm (section 12.4): at every horizon h the updates
    of the episode are redone from its start with the truncated lambda-returns."""
    V, out = np.full(S, v0), []
    for states, rewards, term in eps:
        W = [V.copy()]  # W[k]: the values after horizon k
        T = len(rewards)
        for h in range(1, T + 1):
            w = V.copy()
            for t in range(h):
                g = lambda_return(rewards, states, term, lambda k, W=W: W[k - 1], t, h,
                                  gamma, lam)
                w[states[t]] += alpha * (g - w[states[t]])
            W.append(w)
        V = W[T]
        out.append(V.copy())
    return np.asarray(out)


def off_policy_mc(eps: list[Ep], S: int, gamma: float, v0: float, rho_right: float,
                  rho_left: float, weighted: bool, first_visit: bool = False) -> np.ndarray:
    """Off-policy every-visit (or first-visit) MC prediction (section 5.6), backwards, W
    including A_t."""
    V, C, out = np.full(S, v0), np.zeros(S), []
    for states, rewards, _ in eps:
        g, w = 0.0, 1.0
        for t in reversed(range(len(rewards))):
            g = gamma * g + rewards[t]
            w *= rho_right if states[t + 1] > states[t] else rho_left
            s = states[t]
            if first_visit and s in states[:t]:
                continue
            if weighted:
                C[s] += w
                if C[s] > 0:
                    V[s] += w / C[s] * (g - V[s])
            else:
                C[s] += 1
                V[s] += (w * g - V[s]) / C[s]
        out.append(V.copy())
    return np.asarray(out)


def rms(values: np.ndarray, v_true: np.ndarray, w: np.ndarray) -> np.ndarray:
    return np.sqrt(((values - v_true) ** 2 * w).sum(axis=-1))


def batch(eps: list[Ep], S: int, alpha: float, gamma: float, v0: float, method: str,
          tolerance: float, max_sweeps: int) -> np.ndarray:
    """Batch TD(0) / batch every-visit MC (section 6.3) as the book describes it: after each
    episode, sweep over every stored transition, sum the increments, change the values by
    the sum, until a sweep's summed change is below ``tolerance`` (that sweep not applied)."""
    V, out, seen = np.full(S, v0), [], []
    for ep in eps:
        seen.append(ep)
        for _ in range(max_sweeps):
            inc = np.zeros(S)
            for states, rewards, term in seen:
                g = returns(rewards, gamma)
                for k, r in enumerate(rewards):
                    target = (r + gamma * _boot(V, states, term, k + 1) if method == "td"
                              else g[k])
                    inc[states[k]] += target - V[states[k]]
            if np.abs(alpha * inc).sum() < tolerance:
                break
            V = V + alpha * inc
        out.append(V.copy())
    return np.asarray(out)


def certainty_equivalence(eps: list[Ep], S: int, gamma: float, v0: float) -> np.ndarray:
    """Batch TD(0)'s limit: the exact values of the maximum-likelihood model of the
    episodes (unvisited states keep ``v0``)."""
    N, R, C = np.zeros(S), np.zeros(S), np.zeros((S, S))
    for states, rewards, term in eps:
        for k, r in enumerate(rewards):
            N[states[k]] += 1
            R[states[k]] += r
            if not (term and k == len(rewards) - 1):
                C[states[k], states[k + 1]] += 1
    seen = N > 0
    V = np.full(S, v0, dtype=float)
    A = np.diag(N[seen]) - gamma * C[np.ix_(seen, seen)]
    V[seen] = np.linalg.solve(A, R[seen] + gamma * C[np.ix_(seen, ~seen)] @ V[~seen])
    return V


def mean_returns(eps: list[Ep], S: int, gamma: float, v0: float) -> np.ndarray:
    """Batch Monte Carlo's limit: the mean of the every-visit returns from each state."""
    total, n = np.zeros(S), np.zeros(S)
    for states, rewards, _ in eps:
        for k, g in enumerate(returns(rewards, gamma)):
            total[states[k]] += g
            n[states[k]] += 1
    return np.where(n > 0, total / np.maximum(n, 1), v0)

"""Sequential NumPy reference for the tabular learners on small grid worlds.

This module is a plain, loop-based implementation of the agent and environments that the
vectorized trainers reproduce. It handles one agent and one seed at a time, with a single
``np.random.RandomState(seed)`` per run, and is used by the test-suite as an oracle.

Conventions shared with the batched code:

* states are flat indices ``row * n_cols + col``;
* actions are ``0=up, 1=right, 2=down, 3=left``; moves are clipped at the grid edges;
* the agent explores when ``rng.random() < epsilon`` and then draws ``rng.randint(4)``,
  otherwise it acts greedily with ``argmax`` (the first maximum wins ties);
* the Q-learning target is ``r + gamma * max(Q[s'])`` without terminal masking. The goal
  state is never updated, so its Q-values stay at zero.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

N_ACTIONS = 4
UP, RIGHT, DOWN, LEFT = 0, 1, 2, 3
ARROWS = "^>v<"
ENVS = ("simple", "windy", "stochastic")

WINDY_ROWS = 7
WINDY_COLS = 10
WINDY_START = 3 * WINDY_COLS + 0
WINDY_GOAL = 3 * WINDY_COLS + 7
WINDY_WIND = (0, 0, 0, 1, 1, 1, 2, 2, 1, 0)

_DROW = (-1, 0, 1, 0)
_DCOL = (0, 1, 0, -1)

StepFn = Callable[[int, int], tuple[int, float, bool]]


def _move(row: int, col: int, action: int, n_rows: int, n_cols: int) -> tuple[int, int]:
    """Apply one cardinal move, clipped to an ``n_rows x n_cols`` grid."""
    row = min(max(row + _DROW[action], 0), n_rows - 1)
    col = min(max(col + _DCOL[action], 0), n_cols - 1)
    return row, col


def simple_step(state: int, action: int, size: int = 4) -> tuple[int, float, bool]:
    """Step the ``size x size`` grid: start top-left, goal bottom-right.

    Returns ``(next_state, reward, done)`` with reward +1.0 (and done) on reaching the goal,
    -0.01 otherwise.
    """
    row, col = divmod(state, size)
    row, col = _move(row, col, action, size, size)
    next_state = row * size + col
    if next_state == size * size - 1:
        return next_state, 1.0, True
    return next_state, -0.01, False


def windy_step(state: int, action: int) -> tuple[int, float, bool]:
    """Step the 7x10 windy grid (start (3, 0), goal (3, 7)).

    The wind of the column the agent is in *before* the move pushes it up after the move
    (row clipped at 0). Reward is -1 per step and 0 on the transition that reaches the goal.
    """
    row, col = divmod(state, WINDY_COLS)
    wind = WINDY_WIND[col]
    row, col = _move(row, col, action, WINDY_ROWS, WINDY_COLS)
    row = max(row - wind, 0)
    next_state = row * WINDY_COLS + col
    if next_state == WINDY_GOAL:
        return next_state, 0.0, True
    return next_state, -1.0, False


def stochastic_step(
    state: int, action: int, size: int, p_success: float, rng: np.random.RandomState
) -> tuple[int, float, bool]:
    """Step the simple grid with noisy actuators.

    With probability ``p_success`` the chosen action is executed, otherwise a uniformly
    random *different* action is. No random numbers are drawn when ``p_success >= 1``.
    """
    if p_success < 1.0 and rng.random() >= p_success:
        other = rng.randint(N_ACTIONS - 1)
        action = other if other < action else other + 1
    return simple_step(state, action, size)


def env_layout(env: str, size: int = 4) -> tuple[int, int]:
    """Return ``(n_states, start_state)`` for an environment name."""
    if env in ("simple", "stochastic"):
        return size * size, 0
    if env == "windy":
        return WINDY_ROWS * WINDY_COLS, WINDY_START
    raise ValueError(f"unknown env {env!r}; expected one of {ENVS}")


def make_step(
    env: str, size: int = 4, p_success: float = 1.0, rng: np.random.RandomState | None = None
) -> StepFn:
    """Return a ``step(state, action)`` callable for the named environment."""
    if env == "simple":
        return lambda s, a: simple_step(s, a, size)
    if env == "windy":
        return windy_step
    if env == "stochastic":
        if rng is None:
            raise ValueError("the stochastic grid needs an rng")
        return lambda s, a: stochastic_step(s, a, size, p_success, rng)
    raise ValueError(f"unknown env {env!r}; expected one of {ENVS}")


def epsilon_schedule(epsilon: float | Sequence[float] | np.ndarray, n_episodes: int) -> np.ndarray:
    """Broadcast a constant or per-episode epsilon to a float64 array of length n_episodes."""
    eps = np.asarray(epsilon, dtype=np.float64)
    if eps.ndim == 0:
        return np.full(n_episodes, float(eps))
    if eps.shape != (n_episodes,):
        raise ValueError(f"epsilon schedule has shape {eps.shape}, expected ({n_episodes},)")
    return eps


def run_q_learning(
    env: str,
    n_episodes: int,
    max_steps: int,
    alpha: float,
    gamma: float,
    epsilon: float | Sequence[float] | np.ndarray,
    seed: int,
    p_success: float = 1.0,
    size: int = 4,
) -> dict[str, np.ndarray | int]:
    """Train one epsilon-greedy Q-learning agent and record its learning curve.

    Returns a dict with ``returns`` (undiscounted return per episode, float64), ``lengths``
    (steps per episode), ``q`` (final ``n_states x 4`` table), ``explore`` (number of steps
    on which the epsilon coin chose a random action) and ``visited`` (number of distinct
    states that appeared as ``s`` or ``s'`` in an update).
    """
    rng = np.random.RandomState(seed)
    n_states, start = env_layout(env, size)
    step = make_step(env, size, p_success, rng)
    eps = epsilon_schedule(epsilon, n_episodes)

    q = np.zeros((n_states, N_ACTIONS))
    seen = np.zeros(n_states, dtype=bool)
    returns = np.zeros(n_episodes)
    lengths = np.zeros(n_episodes, dtype=np.int64)
    explore = 0

    for episode in range(n_episodes):
        e = eps[episode]
        state = start
        total = 0.0
        steps = 0
        for _ in range(max_steps):
            if rng.random() < e:
                action = rng.randint(N_ACTIONS)
                explore += 1
            else:
                action = int(np.argmax(q[state]))
            next_state, reward, done = step(state, action)
            seen[state] = True
            seen[next_state] = True
            target = reward + gamma * np.max(q[next_state])
            q[state, action] += alpha * (target - q[state, action])
            total += reward
            state = next_state
            steps += 1
            if done:
                break
        returns[episode] = total
        lengths[episode] = steps

    return {
        "returns": returns,
        "lengths": lengths,
        "q": q,
        "explore": explore,
        "visited": int(seen.sum()),
    }


def _epsilon_greedy(
    q_row: np.ndarray, epsilon: float, rng: np.random.RandomState
) -> tuple[int, bool]:
    if rng.random() < epsilon:
        return int(rng.randint(N_ACTIONS)), True
    return int(np.argmax(q_row)), False


def _softmax(theta_row: np.ndarray, temperature: float) -> np.ndarray:
    z = theta_row / temperature
    e = np.exp(z - z.max())
    return e / e.sum()


def run_dyna_q(
    env: str, n_episodes: int, max_steps: int, alpha: float, gamma: float, epsilon: float,
    planning_steps: int, seed: int, p_success: float = 1.0,
) -> dict[str, np.ndarray]:
    """Tabular Dyna-Q (Sutton & Barto 2018, Sec. 8.2), one agent.

    After each real Q-learning update the model stores the last ``(r, s', done)`` seen
    from ``(s, a)`` and ``planning_steps`` Q-learning updates are made, each on a random
    previously observed state and a random action previously taken in it.
    """
    rng = np.random.RandomState(seed)
    n_states, start = env_layout(env)
    step = make_step(env, 4, p_success, rng)
    q = np.zeros((n_states, N_ACTIONS))
    model: dict[tuple[int, int], tuple[float, int, bool]] = {}
    tried: dict[int, list[int]] = {}  # observed state -> actions taken there (in order)
    returns, lengths = np.zeros(n_episodes), np.zeros(n_episodes, np.int64)
    for episode in range(n_episodes):
        state, total, steps = start, 0.0, 0
        for _ in range(max_steps):
            action, _ = _epsilon_greedy(q[state], epsilon, rng)
            nxt, reward, done = step(state, action)
            target = reward + (0.0 if done else gamma * np.max(q[nxt]))
            q[state, action] += alpha * (target - q[state, action])
            if (state, action) not in model:
                tried.setdefault(state, []).append(action)
            model[(state, action)] = (reward, nxt, done)
            states = list(tried)
            for _ in range(planning_steps):
                ps = states[rng.randint(len(states))]
                pa = tried[ps][rng.randint(len(tried[ps]))]
                pr, pn, pd = model[(ps, pa)]
                target = pr + (0.0 if pd else gamma * np.max(q[pn]))
                q[ps, pa] += alpha * (target - q[ps, pa])
            total += reward
            state = nxt
            steps += 1
            if done:
                break
        returns[episode], lengths[episode] = total, steps
    return {"returns": returns, "lengths": lengths, "q": q}


def run_lambda(
    algo: str, env: str, n_episodes: int, max_steps: int, alpha: float, gamma: float,
    epsilon: float, lam: float, trace: str, seed: int, p_success: float = 1.0,
) -> dict[str, np.ndarray]:
    """Watkins's Q(lambda) (``algo="q"``) or SARSA(lambda) (``"sarsa"``) with accumulating
    or replacing traces (Sutton & Barto 2018, Secs. 12.7 and 12.10), one agent, written
    from the book independently of jaxgrid.

    Per step: choose ``a`` (Q: epsilon-greedy now; SARSA: the ``a'`` chosen at the previous
    step, or epsilon-greedy at an episode's start); step; ``delta = r + gamma * Q(s', a*)
    - Q(s, a)`` with ``a* = argmax Q(s')`` (Q) or ``a'`` epsilon-greedy from ``Q(s')``
    (SARSA, chosen before the update), 0 bootstrap at the goal; Q(lambda) first cuts the
    traces to 0 if ``a`` is not greedy (``Q(s, a) < max Q(s)``); ``E(s, a) += 1`` or ``= 1``;
    ``Q += alpha * delta * E``; ``E *= gamma * lam``; traces reset each episode.
    """
    rng = np.random.RandomState(seed)
    n_states, start = env_layout(env)
    step = make_step(env, 4, p_success, rng)
    q = np.zeros((n_states, N_ACTIONS))
    returns, lengths = np.zeros(n_episodes), np.zeros(n_episodes, np.int64)
    for episode in range(n_episodes):
        e = np.zeros_like(q)
        state, total, steps = start, 0.0, 0
        action, _ = _epsilon_greedy(q[state], epsilon, rng)
        for _ in range(max_steps):
            if algo == "q" and steps > 0:
                action, _ = _epsilon_greedy(q[state], epsilon, rng)
            nxt, reward, done = step(state, action)
            if algo == "q":
                if q[state, action] < q[state].max():
                    e[:] = 0.0
                boot = np.max(q[nxt])
            else:
                next_action, _ = _epsilon_greedy(q[nxt], epsilon, rng)
                boot = q[nxt, next_action]
            delta = reward + (0.0 if done else gamma * boot) - q[state, action]
            e[state, action] = 1.0 if trace == "replacing" else e[state, action] + 1.0
            q += alpha * delta * e
            e *= gamma * lam
            total += reward
            state = nxt
            steps += 1
            if algo == "sarsa":
                action = next_action
            if done:
                break
        returns[episode], lengths[episode] = total, steps
    return {"returns": returns, "lengths": lengths, "q": q}


def _episode(policy, state: int, step: StepFn, max_steps: int):
    """Play one episode; ``policy(s) -> a``. Returns the lists of s, a, r."""
    ss, aa, rr = [], [], []
    for _ in range(max_steps):
        action = policy(state)
        nxt, reward, done = step(state, action)
        ss.append(state)
        aa.append(action)
        rr.append(reward)
        state = nxt
        if done:
            break
    return ss, aa, rr


def _returns_to_go(rewards: list[float], gamma: float) -> np.ndarray:
    g, out = 0.0, np.zeros(len(rewards))
    for t in range(len(rewards) - 1, -1, -1):
        g = gamma * g + rewards[t]
        out[t] = g
    return out


def run_mc_control(
    env: str, n_episodes: int, max_steps: int, alpha: float, gamma: float, epsilon: float,
    seed: int, p_success: float = 1.0,
) -> dict[str, np.ndarray]:
    """On-policy first-visit Monte Carlo control with a constant step size (S&B Sec. 5.4)."""
    rng = np.random.RandomState(seed)
    n_states, start = env_layout(env)
    step = make_step(env, 4, p_success, rng)
    q = np.zeros((n_states, N_ACTIONS))
    returns, lengths = np.zeros(n_episodes), np.zeros(n_episodes, np.int64)
    for episode in range(n_episodes):
        ss, aa, rr = _episode(lambda s: _epsilon_greedy(q[s], epsilon, rng)[0], start, step,
                              max_steps)
        g = _returns_to_go(rr, gamma)
        first: dict[tuple[int, int], float] = {}
        for t, pair in enumerate(zip(ss, aa, strict=True)):
            first.setdefault(pair, g[t])
        for (s, a), target in first.items():
            q[s, a] += alpha * (target - q[s, a])
        returns[episode], lengths[episode] = sum(rr), len(rr)
    return {"returns": returns, "lengths": lengths, "q": q}


def run_reinforce(
    env: str, n_episodes: int, max_steps: int, alpha: float, gamma: float,
    alpha_baseline: float, temperature: float, seed: int, p_success: float = 1.0,
) -> dict[str, np.ndarray]:
    """REINFORCE with a state-value baseline, tabular softmax policy (S&B Sec. 13.4),
    without the ``gamma^t`` factor; updates made in time order at episode end."""
    rng = np.random.RandomState(seed)
    n_states, start = env_layout(env)
    step = make_step(env, 4, p_success, rng)
    theta, v = np.zeros((n_states, N_ACTIONS)), np.zeros(n_states)
    returns, lengths = np.zeros(n_episodes), np.zeros(n_episodes, np.int64)

    def policy(s: int) -> int:
        return int(rng.choice(N_ACTIONS, p=_softmax(theta[s], temperature)))

    for episode in range(n_episodes):
        ss, aa, rr = _episode(policy, start, step, max_steps)
        g = _returns_to_go(rr, gamma)
        for t, (s, a) in enumerate(zip(ss, aa, strict=True)):
            delta = g[t] - v[s]
            v[s] += alpha_baseline * delta
            grad = (np.eye(N_ACTIONS)[a] - _softmax(theta[s], temperature)) / temperature
            theta[s] += alpha * delta * grad
        returns[episode], lengths[episode] = sum(rr), len(rr)
    return {"returns": returns, "lengths": lengths, "q": theta}


def run_actor_critic(
    env: str, n_episodes: int, max_steps: int, alpha: float, gamma: float,
    alpha_critic: float, temperature: float, seed: int, p_success: float = 1.0,
) -> dict[str, np.ndarray]:
    """One-step actor-critic, tabular softmax actor and state-value critic (S&B Sec. 13.5),
    without the ``gamma^t`` factor."""
    rng = np.random.RandomState(seed)
    n_states, start = env_layout(env)
    step = make_step(env, 4, p_success, rng)
    theta, v = np.zeros((n_states, N_ACTIONS)), np.zeros(n_states)
    returns, lengths = np.zeros(n_episodes), np.zeros(n_episodes, np.int64)
    for episode in range(n_episodes):
        state, total, steps = start, 0.0, 0
        for _ in range(max_steps):
            pi = _softmax(theta[state], temperature)
            action = int(rng.choice(N_ACTIONS, p=pi))
            nxt, reward, done = step(state, action)
            delta = reward + (0.0 if done else gamma * v[nxt]) - v[state]
            v[state] += alpha_critic * delta
            theta[state] += alpha * delta * (np.eye(N_ACTIONS)[action] - pi) / temperature
            total += reward
            state = nxt
            steps += 1
            if done:
                break
        returns[episode], lengths[episode] = total, steps
    return {"returns": returns, "lengths": lengths, "q": theta}


def greedy_rollouts(
    q: np.ndarray,
    env: str,
    n_episodes: int = 1,
    max_steps: int = 100,
    p_success: float = 1.0,
    size: int = 4,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Run greedy-only (epsilon=0) episodes with a fixed Q table; return (returns, lengths)."""
    rng = np.random.RandomState(seed)
    _, start = env_layout(env, size)
    step = make_step(env, size, p_success, rng)
    returns = np.zeros(n_episodes)
    lengths = np.zeros(n_episodes, dtype=np.int64)
    for episode in range(n_episodes):
        state = start
        total = 0.0
        steps = 0
        for _ in range(max_steps):
            state, reward, done = step(state, int(np.argmax(q[state])))
            total += reward
            steps += 1
            if done:
                break
        returns[episode] = total
        lengths[episode] = steps
    return returns, lengths


def greedy_episode_lengths(
    q: np.ndarray,
    env: str,
    n_episodes: int = 1,
    max_steps: int = 100,
    p_success: float = 1.0,
    size: int = 4,
    seed: int = 0,
) -> np.ndarray:
    """Lengths of greedy-only episodes (``max_steps`` when the goal is never reached)."""
    return greedy_rollouts(q, env, n_episodes, max_steps, p_success, size, seed)[1]


def evaluate_greedy(
    q: np.ndarray,
    env: str,
    n_episodes: int = 100,
    max_steps: int = 100,
    p_success: float = 1.0,
    size: int = 4,
    seed: int = 0,
) -> float:
    """Mean undiscounted return of greedy-only episodes."""
    return float(greedy_rollouts(q, env, n_episodes, max_steps, p_success, size, seed)[0].mean())


def policy_arrows(q: np.ndarray, n_rows: int, n_cols: int, goal: int) -> str:
    """Render the greedy policy as a grid of arrows, with ``G`` at the goal."""
    lines = []
    for row in range(n_rows):
        cells = []
        for col in range(n_cols):
            s = row * n_cols + col
            cells.append("G" if s == goal else ARROWS[int(np.argmax(q[s]))])
        lines.append(" ".join(cells))
    return "\n".join(lines)


def _demo(seed: int = 42) -> None:
    """Print the 4x4 Q-learning summary (eps=0.2, alpha=0.1, gamma=0.99, 1000 episodes)."""
    size = 4
    out = run_q_learning("simple", 1000, 100, alpha=0.1, gamma=0.99, epsilon=0.2, seed=seed)
    returns, lengths, q = out["returns"], out["lengths"], out["q"]
    print(f"=== Q-Learning Training (seed={seed}) ===")
    for i in (0, 100, 300, 500, 900):
        print(
            f"  Episodes {i}-{i + 99}: avg reward={returns[i : i + 100].mean():.3f}, "
            f"avg steps={lengths[i : i + 100].mean():.1f}"
        )
    print("\nLearned policy:")
    print(policy_arrows(q, size, size, size * size - 1))
    print("\nQ-values (max per state):")
    for row in range(size):
        print(" ".join(f"{q[row * size + col].max():>7.3f}" for col in range(size)))
    print(f"\nstates visited={out['visited']}, exploration actions={out['explore']}")


if __name__ == "__main__":
    _demo()

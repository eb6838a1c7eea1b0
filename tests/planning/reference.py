"""A one-agent NumPy Dyna-Q / Dyna-Q+ written from the book's box (Sutton & Barto, section
8.3), independent of jaxgrid.planning's code: plain loops over one run, float32 values.

Its random numbers come from a ``draw(t, stream)`` callable returning two uniforms in [0,
1): either the run's own Threefry words (:func:`threefry_draw`: then it must agree with
jaxgrid step for step) or a NumPy generator (:func:`numpy_draw`: an independent sample of
runs, compared statistically)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from jaxgrid import rng
from jaxgrid.host import cpu_info
from jaxgrid.planning import World, dyna

HAS_FMA = "fma" in cpu_info().isa
Draw = Callable[[int, int], tuple[float, float]]


def threefry_draw(seed: int, run: int, n_steps: int, n: int) -> Draw:
    """The words jaxgrid's run ``run`` draws, as uniforms (computed once, vectorised)."""
    key = rng.lane_keys(seed, np.asarray([run]))[0]
    t = np.repeat(np.arange(n_steps, dtype=np.uint32), n + 1)
    streams = np.tile(np.asarray([rng.AGENT] + [dyna.PLAN + j for j in range(n)],
                                 np.uint32), n_steps)
    x0, x1 = rng.random_words(np.full(t.shape, key[0]), np.full(t.shape, key[1]), t, streams)
    u0 = np.asarray(rng.uniform24(x0)).reshape(n_steps, n + 1)
    u1 = np.asarray(rng.uniform24(x1)).reshape(n_steps, n + 1)

    def draw(step: int, stream: int) -> tuple[float, float]:
        col = 0 if stream == rng.AGENT else stream - dyna.PLAN + 1
        return u0[step, col], u1[step, col]

    return draw


def numpy_draw(generator: np.random.Generator) -> Draw:
    def draw(step: int, stream: int) -> tuple[float, float]:
        u = generator.random(2).astype(np.float32)
        return u[0], u[1]

    return draw


def fma(a: np.float32, b: np.float32, c: np.float32) -> np.float32:
    """``a * b + c`` as XLA:CPU computes the planning reward ``r + kappa sqrt(tau)`` and the
    update ``Q + alpha (target - Q)`` where the CPU has FMA (it contracts each multiply and
    add into one rounding; the target's select stops it there): the product is
    exact in float64 and the sum is rounded twice (to float64, then float32), which differs
    from one rounding with probability about 2**-29 per operation. Without FMA, two float32
    roundings."""
    if not HAS_FMA:
        return np.float32(a * b) + c
    return np.float32(np.float64(a) * np.float64(b) + np.float64(c))


def _nth(mask: np.ndarray, u: np.float32) -> int:
    idx = np.flatnonzero(mask)
    return int(idx[min(int(u * np.float32(len(idx))), len(idx) - 1)])


def dyna_run(world: World, n_steps: int, draw: Draw, *, n: int, alpha: float, gamma: float,
             epsilon: float, kappa: float = 0.0, untried: bool = False,
             trace: list[np.ndarray] | None = None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cumulative reward and episodes after each time step, and the final Q (and a copy of
    Q after every step appended to ``trace``, if given)."""
    nxt, rew, goal = world.tables()
    S, A = world.n_states, 4
    alpha, gamma, epsilon, kappa = map(np.float32, (alpha, gamma, epsilon, kappa))
    q = np.zeros((S, A), np.float32)
    model = {}  # (s, a) -> (r, s2, goal): the last observed transition
    last = np.ones((S, A), np.int64)  # untried pairs: last tried at time 1
    visited: list[int] = []
    s, total, episodes = world.start_state, np.float32(0.0), 0
    cum, eps = np.zeros(n_steps, np.float32), np.zeros(n_steps, np.int64)

    def update(s, a, r, s2, done):
        target = r if done else r + np.float32(gamma * q[s2].max())
        q[s, a] = fma(alpha, target - q[s, a], q[s, a])

    for t in range(n_steps):
        p = world.phase(t)
        u0, u1 = draw(t, rng.AGENT)
        explore = u0 < epsilon
        a = min(int(u1 * np.float32(A)), A - 1) if explore else _nth(q[s] == q[s].max(), u1)
        r, s2, done = rew[p, s, a], int(nxt[p, s, a]), bool(goal[p, s, a])
        update(s, a, r, s2, done)
        if s not in visited:
            visited.append(s)
        model[s, a] = (r, s2, done)
        last[s, a] = t + 1
        for j in range(n):
            v0, v1 = draw(t, dyna.PLAN + j)
            ps = visited[min(int(v0 * np.float32(len(visited))), len(visited) - 1)]
            if untried:
                pa = min(int(v1 * np.float32(A)), A - 1)
            else:
                pa = _nth(np.asarray([(ps, b) in model for b in range(A)]), v1)
            mr, ms2, mdone = model.get((ps, pa), (np.float32(0.0), ps, False))
            tau = np.float32(t + 1 - last[ps, pa])
            update(ps, pa, fma(kappa, np.sqrt(tau), mr), ms2, mdone)
        total = total + r
        episodes += done
        s = world.start_state if done else s2
        cum[t], eps[t] = total, episodes
        if trace is not None:
            trace.append(q.copy())
    return cum, eps, q


def greedy_length(world: World, q: np.ndarray, phase: int = 0,
                  tables: tuple[np.ndarray, ...] | None = None) -> int:
    """Steps of the greedy path (ties: the lowest action) from the start to a goal of map
    ``phase``; a large number if it loops (``tables``: ``world.tables()``, precomputed)."""
    nxt, _, goal = world.tables() if tables is None else tables
    x, seen = world.start_state, 0
    while seen <= world.n_states:
        a = int(np.argmax(q[x]))
        seen += 1
        if goal[phase, x, a]:
            return seen
        x = int(nxt[phase, x, a])
    return 10**9


def sweeping_run(world: World, n_steps: int, draw: Draw, *, n: int, alpha: float,
                 gamma: float, epsilon: float, theta: float, queue_size: int | None = None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """Prioritized sweeping from the book's box (section 8.4) with a dict as the queue:
    cumulative reward, episodes and updates after each step, the final Q, and the updates
    made when the greedy policy (lowest action on ties) first took a shortest path."""
    nxt, rew, goal = world.tables()
    shortest = world.shortest_paths()
    S, A = world.n_states, 4
    limit = int(shortest.max())
    alpha, gamma, epsilon, theta = map(np.float32, (alpha, gamma, epsilon, theta))
    q = np.zeros((S, A), np.float32)
    model: dict[tuple[int, int], tuple[np.float32, int, bool]] = {}
    queue: dict[tuple[int, int], np.float32] = {}
    bound = S * A if queue_size is None else queue_size
    s, total, episodes, updates, solved = world.start_state, np.float32(0.0), 0, 0, -1
    cum, eps, ups = (np.zeros(n_steps, np.float32), np.zeros(n_steps, np.int64),
                     np.zeros(n_steps, np.int64))

    def gap(r, done, v, q_sa):
        return abs(r + (np.float32(0.0) if done else np.float32(gamma * v)) - q_sa)

    def push(items):
        for pair, p in items:
            if p > theta:
                queue[pair] = max(queue.get(pair, np.float32(0.0)), p)
        if len(queue) > bound:  # keep the highest priorities, the lower index on ties
            ranked = sorted(queue, key=lambda sa: (-queue[sa], sa[0] * A + sa[1]))
            for pair in ranked[bound:]:
                del queue[pair]

    for t in range(n_steps):
        p = world.phase(t)
        u0, u1 = draw(t, rng.AGENT)
        explore = u0 < epsilon
        a = min(int(u1 * np.float32(A)), A - 1) if explore else _nth(q[s] == q[s].max(), u1)
        r, s2, done = rew[p, s, a], int(nxt[p, s, a]), bool(goal[p, s, a])
        model[s, a] = (r, s2, done)
        push([((s, a), gap(r, done, q[s2].max(), q[s, a]))])
        for _ in range(n):
            if not queue:
                break
            ps, pa = min(queue, key=lambda sa: (-queue[sa], sa[0] * A + sa[1]))
            del queue[ps, pa]
            mr, ms2, mdone = model[ps, pa]
            target = mr if mdone else mr + np.float32(gamma * q[ms2].max())
            q[ps, pa] = fma(alpha, target - q[ps, pa], q[ps, pa])
            updates += 1
            push([((b, c), gap(br, bd, q[ps].max(), q[b, c]))
                  for (b, c), (br, bs2, bd) in model.items() if bs2 == ps])
        x, length = world.start_state, 0
        while length <= limit and not goal[p, x, int(np.argmax(q[x]))]:
            x, length = int(nxt[p, x, int(np.argmax(q[x]))]), length + 1
        if solved < 0 and length + 1 == shortest[p]:
            solved = updates
        total = total + r
        episodes += done
        s = world.start_state if done else s2
        cum[t], eps[t], ups[t] = total, episodes, updates
    return cum, eps, ups, q, solved

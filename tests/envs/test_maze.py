"""Mazes from text: the sampled step against the exact model (deterministic: exact), the
book's shortest paths by breadth-first search against value iteration's greedy paths, bad
maps, training and the registry. No statistical checks."""

from __future__ import annotations

from collections import deque

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxgrid
from jaxgrid.envs import BlockingMaze, DynaMaze, Maze, ShortcutMaze
from jaxgrid.envs import maze as mz
from jaxgrid.solvers import value_iteration

#: Two goals, a cliff next to the start and walls: every kind of cell.
CLIFF_MAP = """
    S.C..
    .#C#G
    ...#.
    G....
"""


def _bfs(rows: tuple[str, ...]) -> int:
    """Fewest moves from S to a G, through free cells (a second statement of the map)."""
    cols = len(rows[0])
    cells = {(r, c): ch for r, row in enumerate(rows) for c, ch in enumerate(row)}
    start = next(k for k, ch in cells.items() if ch == "S")
    dist, queue = {start: 0}, deque([start])
    while queue:
        r, c = queue.popleft()
        if cells[(r, c)] == "G":
            return dist[(r, c)]
        for nxt in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
            if cells.get(nxt, "#") not in "#C" and nxt not in dist and 0 <= nxt[1] < cols:
                dist[nxt] = dist[(r, c)] + 1
                queue.append(nxt)
    raise AssertionError("no path")


def _greedy_path(env: Maze, gamma: float = 0.95) -> list[int]:
    """States visited by value iteration's greedy policy from the start to a goal."""
    m = env.model()
    _, _, pol = value_iteration(m.P, m.R, m.terminal, gamma)
    path = [env.start_state]
    while not m.terminal[path[-1]]:
        path.append(int(np.argmax(m.P[path[-1], pol[path[-1]]])))
        assert len(path) <= env.n_states
    return path


@pytest.mark.parametrize("env", [DynaMaze(), BlockingMaze("before"), ShortcutMaze("after"),
                                 Maze.from_text(CLIFF_MAP)], ids=repr)
def test_sampled_step_equals_the_model(env):
    """Every state and action, once (the step is deterministic): the next state is the
    model's one successor, the reward its reward, the terminal flags its flags."""
    m = env.model()
    s, a = np.meshgrid(np.arange(env.n_states), np.arange(4), indexing="ij")
    s, a = jnp.asarray(s.ravel(), jnp.int32), jnp.asarray(a.ravel(), jnp.int32)

    def f(s, a, params):
        s2, event = env.transition(s, a, (), params)
        return s2, env.reward(s, a, s2, event, params), env.is_terminal(s, params)

    s2, r, term = (np.asarray(x) for x in jax.jit(f)(s, a, env.default_params()))
    assert set(np.unique(m.P)) == {0.0, 1.0}
    np.testing.assert_array_equal(m.P[np.asarray(s), np.asarray(a), s2], 1.0)
    np.testing.assert_allclose(r, m.R[np.asarray(s), np.asarray(a)], rtol=0, atol=0)
    np.testing.assert_array_equal(term, m.terminal[np.asarray(s)])


def test_cliff_goals_walls_and_rewards():
    env = Maze.from_text(CLIFF_MAP)
    p = env.make_params(goal_reward=10.0, step_reward=-1.0, cliff_reward=-50.0)
    m = env.model(p)
    assert env.grid_shape == (4, 5) and env.start_state == 0 and env.goal_states == (9, 15)
    assert env.n_events == 2
    # right from (0, 1) into the cliff: back to the start, -50, not the end
    np.testing.assert_array_equal(m.P[1, 1, 0], 1.0)          # action 1 = right
    assert m.R[1, 1] == -50.0 and not m.terminal[0]
    # bumps into a wall or the border stay put at step_reward; a goal pays goal_reward
    assert m.P[0, 0, 0] == 1.0 and m.R[0, 0] == -1.0          # up, off the border
    assert m.P[5, 1, 5] == 1.0 and m.R[5, 1] == -1.0          # right, into (1, 1) wall
    assert m.P[4, 2, 9] == 1.0 and m.R[4, 2] == 10.0          # down into the goal (1, 4)
    assert m.terminal[[6, 8, 9, 13, 15]].all() and m.terminal.sum() == 5  # walls, goals
    assert len(_greedy_path(env, 0.9)) - 1 == _bfs(env.map) == 3


def test_dyna_maze_optimum_is_the_14_step_path():
    """Figure 8.2: 14 steps from (2, 0) to (0, 8); V*(start) = 0.95^13 (reward +1 on
    entering the goal, gamma = 0.95)."""
    env = DynaMaze()
    assert env.map == mz.DYNA_MAZE and env.start_state == 2 * 9 and env.goal_state == 8
    walls = [divmod(i, 9) for i in np.flatnonzero(env._wall)]
    assert walls == [(0, 7), (1, 2), (1, 7), (2, 2), (2, 7), (3, 2), (4, 5)]
    path = _greedy_path(env)
    assert len(path) - 1 == _bfs(env.map) == 14 and path[-1] == env.goal_state
    m = env.model()
    V, _, _ = value_iteration(m.P, m.R, m.terminal, 0.95)
    np.testing.assert_allclose(V[env.start_state], 0.95 ** 13, rtol=1e-12)


@pytest.mark.parametrize(("cls", "phase", "steps", "gap"), [
    (BlockingMaze, "before", 10, 8), (BlockingMaze, "after", 16, 0),
    (ShortcutMaze, "before", 16, 0), (ShortcutMaze, "after", 10, 8)])
def test_blocking_and_shortcut_shortest_paths(cls, phase, steps, gap):
    """Figures 8.4 and 8.5: the greedy path of value iteration is a shortest path (BFS)
    and passes the wall along row 3 through the gap at column ``gap`` (right: 10 steps
    from (5, 3); left: 16)."""
    env = cls(phase)
    assert env.start_state == 5 * 9 + 3 and env.goal_states == (8,)
    assert [c for c, ch in enumerate(env.map[3]) if ch == "."] == (
        [8] if (cls, phase) == (BlockingMaze, "before") else
        [0, 8] if (cls, phase) == (ShortcutMaze, "after") else [0])
    path = _greedy_path(env)
    assert len(path) - 1 == _bfs(env.map) == steps
    assert [s % 9 for s in path if s // 9 == 3] == [gap]


@pytest.mark.parametrize(("text", "message"), [
    ("", "map must have at least one row"),
    ("S.G\n..", "map rows must have equal lengths: row 0 has 3 characters, row 1 has 2"),
    ("S.x.G", "unknown character 'x' at \\(row 0, column 2\\)"),
    ("...\n..G", "exactly one start 'S', got 0"),
    ("S.S\n..G", "exactly one start 'S', got 2"),
    ("S..\n...", "at least one goal 'G', got none"),
    ("S#G\n.#.", "no goal 'G' reachable from the start 'S' at \\(0, 0\\)"),
    ("SC.G", "no goal 'G' reachable"),
])
def test_bad_maps_fail_with_one_line(text, message):
    with pytest.raises(ValueError, match=message) as err:
        Maze(text)
    assert "\n" not in str(err.value)


def test_bad_arguments():
    with pytest.raises(TypeError, match="map must be a string or a sequence of row strings"):
        Maze(5)
    with pytest.raises(ValueError, match="unknown phase 'later'"):
        BlockingMaze("later")
    with pytest.raises(ValueError, match="goal_reward"):
        DynaMaze().make_params(goal_reward=float("nan"))


def test_registry_and_training():
    """``make`` builds each registered maze and a saved config rebuilds it; one short
    Q-learning run on the Dyna maze: returns are 0 or +1, +1 exactly when the episode
    ended before ``max_steps`` (it reached the goal), never in under 14 steps."""
    for name, kwargs, expected in [("dyna_maze", {}, DynaMaze()),
                                   ("blocking_maze", {"phase": "after"}, BlockingMaze("after")),
                                   ("shortcut_maze", {}, ShortcutMaze("before")),
                                   ("maze", {"map": CLIFF_MAP}, Maze(CLIFF_MAP))]:
        env = jaxgrid.make(name, **kwargs)
        assert env == expected and env.name == name
        rebuilt = jaxgrid.envs.env_from_config({"env_name": name, "env_args": env.init_args()})
        assert rebuilt == env
    result = jaxgrid.train("dyna_maze", epsilon=0.1, alpha=0.5, gamma=0.95, n_episodes=10,
                           max_steps=400, n_seeds=4, tie_break="random")
    returns, lengths = np.asarray(result.returns), np.asarray(result.lengths)
    assert set(np.unique(returns)) <= {0.0, 1.0}
    np.testing.assert_array_equal(returns == 1.0, lengths < 400)
    assert lengths.min() >= 14  # no episode beats the shortest path

"""Lanes: what both compiled loops share.

A *lane* is one seed of one setting. A compiled call trains a multiple of
``LANES_PER_BLOCK`` lanes per device; each device runs its blocks one after another
(``lax.map``) and inside a block every array is lane-major. This module holds what the
step loop and the episode loop have in common: the per-lane inputs and outputs, the block
layout and padding, the lanes' keys, the sharding over devices, the cache of compiled
loops, and the copy of results to the host. The fusion barrier is in
:mod:`jaxgrid.layout.fusion`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from jaxgrid import rng
from jaxgrid.layout.fusion import reads_tables
from jaxgrid.learners.checks import HyperparamValues
from jaxgrid.learners.protocol import Context
from jaxgrid.rng import lane_keys

try:  # NumPy >= 2
    from numpy._core import multiarray as _np_multiarray
except ImportError:  # pragma: no cover - NumPy 1.x
    from numpy.core import multiarray as _np_multiarray

#: Lanes per block. Each block's step loop compiles to one XLA:CPU kernel (see
#: ``jaxgrid.host.XLA_OPTIONS``), whose cost per step is a fixed part plus a little per
#: lane; 64 lanes keep a 4x4 grid's Q-tables (16 KiB) in L1 (performance guide: "Lanes
#: per block").
LANES_PER_BLOCK = 64


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class LaneInputs:
    """Per-lane inputs of a compiled call, each with the lane axis first."""

    k0: jax.Array  # uint32 [L]: the lane's key, fold_in(PRNGKey(seed), seed index)
    k1: jax.Array  # uint32 [L]
    hp: dict[str, jax.Array]  # [L] each: alpha, gamma and the learner's hyperparameters
    eps_row: jax.Array  # int32 [L]: row of the epsilon table
    live: jax.Array  # bool [L]: False for padding lanes
    q0: jax.Array  # float32 [L, S*A]: initial table
    env_params: Any  # pytree; scalar fields [L], vector fields [L, k]


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class LaneOutputs:
    """Per-lane outputs; the names are :class:`jaxgrid.Result`'s."""

    returns: jax.Array  # float32 [L, E]
    lengths: jax.Array  # int32 [L, E]
    discounted_returns: jax.Array  # float32 [L, E] or [L, 0]
    q: jax.Array  # float32 [L, S*A]
    explore_counts: jax.Array  # int32 [L]
    states_visited: jax.Array  # int32 [L]
    steps: jax.Array  # int32 [L]
    finite_returns: jax.Array  # bool [L]: every return finite (checked here, not on the host)
    finite_q: jax.Array  # bool [L]: every entry of q finite


#: Host-side dtype and per-lane shape of each output (the per-episode ones end in E).
OUTPUT_LAYOUT = {
    "returns": (np.float32, "E"), "lengths": (np.int32, "E"),
    "discounted_returns": (np.float32, "E"), "q": (np.float32, "SA"),
    "explore_counts": (np.int64, ""), "states_visited": (np.int32, ""), "steps": (np.int64, ""),
}


def block_layout(n_lanes: int, n_devices: int) -> tuple[int, int]:
    """``(lanes_per_block, padded_lanes)`` for a call over ``n_lanes`` lanes.

    Each device gets the same number of blocks of ``LANES_PER_BLOCK`` lanes. A lane's
    result does not depend on the layout (tested bitwise), only on its own key and
    setting.
    """
    per_device = -(-n_lanes // n_devices)
    n_blocks = -(-per_device // LANES_PER_BLOCK)
    return LANES_PER_BLOCK, LANES_PER_BLOCK * n_blocks * n_devices


def pad_lanes(a: Any, n_lanes: int) -> np.ndarray:
    """``a`` along its first axis, padded to ``n_lanes`` by repeating its last entry."""
    a = np.asarray(a)
    pad = n_lanes - a.shape[0]
    if pad == 0:
        return a
    return np.concatenate([a, np.repeat(a[-1:], pad, axis=0)], axis=0)


def lane_inputs(
    env: Any,
    settings: dict[str, np.ndarray],
    hp_names: tuple[str, ...],
    setting_idx: np.ndarray,
    seed_idx: np.ndarray,
    seed: int,
    q0: np.ndarray,
    live: np.ndarray,
) -> LaneInputs:
    """Host-side inputs of one call: lane ``l`` trains seed ``seed_idx[l]`` of setting
    ``setting_idx[l]`` (both already padded to the call's lane count).

    ``settings`` holds per-setting values (``jaxgrid.config.SweepGrid.setting_arrays``):
    the per-lane hyperparameters ``hp_names``, the epsilon-table row and the swept env
    params; ``q0`` is one table ``[1, S*A]`` for every lane or one per lane. An
    environment with per-run instances (``env.instance_fields``) gets those fields from
    :meth:`~jaxgrid.envs.Environment.instance_params` of ``seed`` and each lane's seed
    index, drawn here for this call's lanes only (:func:`instance_leaves`).
    """
    n = len(setting_idx)
    keys = lane_keys(seed, seed_idx)
    q0 = np.broadcast_to(q0, (n, q0.shape[-1])) if q0.shape[0] == 1 else q0
    params = env.default_params()
    leaves = {}
    for name in env.param_names():
        if name in settings:
            leaves[name] = pad_lanes(settings[name][setting_idx], n)
        else:
            base = np.asarray(getattr(params, name))
            leaves[name] = np.broadcast_to(base, (n, *base.shape)).copy()
    # static: the inputs (and so the programs) of environments without instances are as
    # they were
    if getattr(env, "instance_fields", ()):
        leaves.update(instance_leaves(env, seed, seed_idx))
    return LaneInputs(
        k0=keys[:, 0],
        k1=keys[:, 1],
        hp={name: settings[name][setting_idx] for name in hp_names},
        eps_row=settings["epsilon"][setting_idx],
        live=np.asarray(live, bool),
        q0=np.ascontiguousarray(q0, np.float32),
        env_params=type(params)(**leaves),
    )


def instance_leaves(env: Any, seed: int, seed_idx: np.ndarray) -> dict[str, np.ndarray]:
    """The per-lane ``env.instance_fields`` of lanes with seed indices ``seed_idx``:
    :meth:`~jaxgrid.envs.Environment.instance_params` of each distinct run once (the
    settings of a call share their runs' instances), checked against the params' shapes."""
    runs, inverse = np.unique(np.asarray(seed_idx, np.int64), return_inverse=True)
    drawn = env.instance_params(int(seed), runs)
    if not isinstance(drawn, dict) or set(drawn) != set(env.instance_fields):
        got = sorted(drawn) if isinstance(drawn, dict) else type(drawn).__name__
        raise TypeError(f"{env!r}.instance_params must return a dict of its "
                        f"instance_fields {env.instance_fields}, got {got}")
    out = {}
    for name in env.instance_fields:
        value = np.asarray(drawn[name], env.param_dtype(name))
        shape = (len(runs), *env.param_shape(name))
        if value.shape != shape:
            raise ValueError(f"{env!r}.instance_params: {name!r} has shape {value.shape} "
                             f"for {len(runs)} runs, expected {shape}")
        out[name] = np.ascontiguousarray(value[inverse.reshape(-1)])
    return out


def start_states(env: Any, x: LaneInputs, e: jax.Array, params: Any) -> jax.Array:
    """int32 ``[..., B]``: the start states of the lanes' episodes ``e`` (uint32, ``[]`` or
    ``[..., B]``): the fixed start, or drawn from the streams ``rng.START + j`` at counter
    ``e``, the episode's index among the lane's episodes."""
    shape = jnp.broadcast_shapes(jnp.shape(e), x.k0.shape)
    if not env.n_start_uniforms:
        return jnp.full(shape, env.start_state, jnp.int32)
    k0, k1 = jnp.broadcast_to(x.k0, shape), jnp.broadcast_to(x.k1, shape)
    u = tuple(rng.uniform24(rng.random_word(k0, k1, e, rng.START + j))
              for j in range(env.n_start_uniforms))
    return jnp.asarray(env.initial_state(u, params), jnp.int32)


def env_reads_tables(env: Any, x: LaneInputs) -> bool:
    """Whether ``env``'s step reads tables (:func:`jaxgrid.layout.fusion.reads_tables`):
    the loops then put a barrier between the policy and the environment's step."""
    lane_int = jax.ShapeDtypeStruct(x.k0.shape, jnp.int32)
    u = tuple(jax.ShapeDtypeStruct(x.k0.shape, jnp.float32) for _ in range(env.n_uniforms))
    return reads_tables(env.transition, lane_int, lane_int, u, x.env_params)


def context(spec: Any, x: LaneInputs, eps0: jax.Array, one: jax.Array) -> Any:
    """The :class:`~jaxgrid.learners.Context` of a block (both loops build it here)."""
    env = spec.env
    return Context(
        n_states=env.n_states, n_actions=env.n_actions, n_lanes=x.k0.shape[0],
        start_state=env.start_state, s0=start_states(env, x, jnp.uint32(0), x.env_params),
        hp=HyperparamValues(x.hp, spec.learner.name), q0=x.q0, k0=x.k0, k1=x.k1,
        tie_break=spec.tie_break, learner_stream=rng.learner_stream(env.n_uniforms),
        one=one, eps0=eps0, masked_actions=env.available_actions() is not None,
        select_max=spec.strategy.select_max,
        choices={h.name: h.choices for h in spec.learner.hyperparams if h.choices})


def visit_bits(s: jax.Array, n_states: int, seen: jax.Array | None = None) -> jax.Array:
    """``[W, B]`` words with bit ``s`` set (no bit where ``seen`` is False), W = ceil(S / 32).

    One comparison of the words' index with ``s // 32``: built as a stack of one select per
    word, the words were a concatenation, which XLA:CPU computes element by element with a
    choice among its operands (performance guide, "Appendix: measurements")."""
    bit = jnp.left_shift(jnp.uint32(1), (s & 31).astype(jnp.uint32))
    if seen is not None:
        bit = jnp.where(seen, bit, jnp.uint32(0))
    words = jnp.arange((n_states + 31) // 32, dtype=jnp.int32)[:, None]
    return jnp.where(words == (s >> 5)[None], bit[None], jnp.uint32(0))


def count_visited(visited: jax.Array) -> jax.Array:
    """int32 ``[B]``: the states in each lane's bit set ``[W, B]``."""
    return lax.population_count(visited).sum(axis=0).astype(jnp.int32)


def component_major(params: Any) -> Any:
    """Vector-valued env params ``[B, k]`` (the wind) kept ``[k, B]`` for the loop, so
    that reading component j is a contiguous load, not a strided one (performance guide,
    "Appendix: measurements"); ``from_component_major`` gives the env its view."""
    return jax.tree.map(lambda v: lax.optimization_barrier(v.T) if v.ndim == 2 else v, params)


def from_component_major(params: Any) -> Any:
    return jax.tree.map(lambda v: v.T if v.ndim == 2 else v, params)


def _blocks(tree: Any, n_blocks: int, B: int) -> Any:
    """Lane-first leaves [n_blocks*B, ...] -> [n_blocks, B, ...]."""
    return jax.tree.map(lambda v: v.reshape((n_blocks, B) + v.shape[1:]), tree)


def _unblocks(tree: Any) -> Any:
    return jax.tree.map(lambda v: v.reshape((v.shape[0] * v.shape[1],) + v.shape[2:]), tree)


_COMPILED: dict[tuple, Any] = {}


def compiled(run_block: Callable[..., LaneOutputs], spec: Any,
             devices: tuple[jax.Device, ...]) -> Callable[..., LaneOutputs]:
    """A jitted ``f(lane_inputs, *shared) -> LaneOutputs`` running ``run_block(spec, x,
    *shared)`` on every block of ``LANES_PER_BLOCK`` lanes, lanes sharded over ``devices``.

    ``spec`` is the loop's static structure (hashable: it keys this cache with the
    devices); everything else is traced, so new hyperparameter values, epsilon tables
    and ``max_steps`` reuse the compiled code.
    """
    key = (run_block, spec, devices)
    if key in _COMPILED:
        return _COMPILED[key]
    B = LANES_PER_BLOCK

    def local(x: LaneInputs, *shared):
        n_blocks = x.k0.shape[0] // B
        out = lax.map(lambda xi: run_block(spec, xi, *shared), _blocks(x, n_blocks, B))
        return _unblocks(out)

    runner = jax.jit(shard_lanes(local, devices))
    _COMPILED[key] = runner
    return runner


def shard_lanes(local: Any, devices: tuple[jax.Device, ...]) -> Any:
    """``local(x, *shared)`` with the lane axis of every leaf of ``x`` split over ``devices``.

    The other arguments are replicated. With one device, ``local`` itself. A lane's
    numbers do not depend on the device count (tested).
    """
    if len(devices) == 1:
        return local
    from jax.sharding import PartitionSpec as P

    mesh = jax.sharding.Mesh(np.asarray(devices), ("lanes",))
    lanes = P("lanes")

    def fn(x, *shared):
        in_specs = (jax.tree.map(lambda _: lanes, x), *(P() for _ in shared))
        sharded = jax.shard_map(local, mesh=mesh, in_specs=in_specs, out_specs=lanes,
                                check_vma=False)
        return sharded(x, *shared)

    return fn


# --------------------------------------------------------------------------- to the host
def to_host(x: jax.Array, n: int, into: np.ndarray | None = None) -> np.ndarray:
    """The first ``n`` lanes of a lane-sharded device array, as a host array.

    Each device's buffer is read through a zero-copy view (CPU) and copied once into
    ``into`` (or a new array); ``np.asarray`` of the sharded array would assemble it in a
    buffer of its own first.
    """
    if into is None:
        into = host_empty((n, *x.shape[1:]), x.dtype)
    for shard in x.addressable_shards:
        lo = (shard.index[0].start or 0) if shard.index else 0
        if lo >= n:
            continue
        view = np.asarray(shard.data)
        m = min(n - lo, view.shape[0])
        into[lo:lo + m] = view[:m]
    return into


def host_empty(shape: tuple[int, ...], dtype: Any) -> np.ndarray:
    """``np.empty`` without NumPy's transparent-huge-page advice for this allocation.

    NumPy advises the kernel to back large arrays with huge pages. Where the kernel then
    compacts memory synchronously at each fault and gets none (THP ``defrag=madvise``),
    first touch of fresh memory is several times slower (performance guide, "Appendix:
    measurements"). Result arrays are written once, front to back, so they gain little
    from huge pages anyway.
    """
    toggle = getattr(_np_multiarray, "_set_madvise_hugepage", None)
    if toggle is None:
        return np.empty(shape, dtype)
    previous = toggle(False)
    try:
        return np.empty(shape, dtype)
    finally:
        toggle(previous)

"""Shared helpers for the environment tests: a compiled, vectorised sampled step."""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

# Two host devices whatever the core count, so that the device-count tests (one device
# against two, bitwise) run on a one-core machine too.
os.environ.setdefault("JAXGRID_CPU_DEVICES", "2")
# The fixed table strategy of this CPU: a test measures nothing unless it asks to
# (tests/test_strategy.py runs the autotune itself; CI reruns the core tests with it).
os.environ.setdefault("JAXGRID_AUTOTUNE", "0")

import jaxgrid  # noqa: E402, F401  (configures the host devices before JAX starts)
from jaxgrid.envs.base import Environment  # noqa: E402
from jaxgrid.rng import uniform24  # noqa: E402

_SAMPLERS: dict[Environment, Callable] = {}


def pytest_xdist_auto_num_workers(config) -> int | None:
    """``-n auto``: one worker per core this process may run on, not per core of the
    machine (xdist's count through psutil), so that a suite pinned to one core
    (``taskset -c 0``) runs one worker. ``PYTEST_XDIST_AUTO_NUM_WORKERS`` still decides."""
    if "PYTEST_XDIST_AUTO_NUM_WORKERS" in os.environ or not hasattr(os, "sched_getaffinity"):
        return None  # xdist's own count
    return len(os.sched_getaffinity(0))


@pytest.fixture(scope="session", autouse=True)
def _compilation_cache(tmp_path_factory):
    """The experiments and the CLI keep compiled programs on disk; in tests, in this
    session's temporary folder (shared with the test's subprocesses), never the user's."""
    if "JAXGRID_CACHE_DIR" not in os.environ:
        os.environ["JAXGRID_CACHE_DIR"] = str(tmp_path_factory.mktemp("xla-cache"))
    yield


def _sampler(env: Environment) -> Callable:
    """``jit(f)(s, a, u[k, N], params) -> (s2, event, reward, terminated)``, one per structure.

    ``params`` is a traced argument, so new parameter values reuse the compiled code;
    environments that compare equal (same structure) share one entry.
    """
    if env not in _SAMPLERS:

        def f(s, a, u, params):
            us = tuple(u[j] for j in range(env.n_uniforms))
            s2, event = env.transition(s, a, us, params)
            r = env.reward(s, a, s2, event, params)
            return s2, event, r, env.is_terminal(s2, params)

        _SAMPLERS[env] = jax.jit(f)
    return _SAMPLERS[env]


#: Every sampler call is padded to a multiple of this many elements, so each environment
#: structure compiles once (jit specialises on shapes).
CHUNK = 1 << 19


def _sample_step(
    env: Environment, params: Any, s: np.ndarray, a: np.ndarray, key: jax.Array
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One sampled step for each element of the flat arrays ``s`` and ``a``.

    The uniforms are 24-bit uniforms of ``jax.random.bits`` under ``key`` (one key per
    chunk), the same construction the gymnax-style ``step`` uses.
    """
    s = np.asarray(s, np.int32).ravel()
    a = np.asarray(a, np.int32).ravel()
    n = s.size
    n_chunks = max(1, -(-n // CHUNK))
    pad = n_chunks * CHUNK - n
    s = np.concatenate([s, np.full(pad, s[0], np.int32)]).reshape(n_chunks, CHUNK)
    a = np.concatenate([a, np.full(pad, a[0], np.int32)]).reshape(n_chunks, CHUNK)
    params = env.default_params() if params is None else params
    fn = _sampler(env)
    outs = []
    for i, k in enumerate(jax.random.split(key, n_chunks)):
        bits = jax.random.bits(k, (env.n_uniforms, CHUNK), dtype=jnp.uint32)
        outs.append([np.asarray(x) for x in fn(s[i], a[i], uniform24(bits), params)])
    return tuple(np.concatenate([o[j] for o in outs])[:n] for j in range(4))


@pytest.fixture(scope="session")
def sample_step() -> Callable:
    """``sample_step(env, params, s, a, key) -> (s2, event, reward, terminated)`` as NumPy.

    One sampled step per element of the flat arrays ``s`` and ``a``; compiled functions
    are cached per environment structure across tests. Session-scoped, so it can be used
    by Hypothesis tests.
    """
    return _sample_step

"""Counter-based random numbers for the training loop.

Every lane (one seed of one setting) owns a 64-bit key derived from the root seed
and its seed index, and the random words it consumes at its global step ``t`` are
``threefry2x32(key, (t, stream))``. The stream of a lane therefore depends only on
``(seed, seed index)``: not on how many seeds run beside it, on the other settings,
on chunking or on the device count, which is what makes results bitwise
reproducible. Settings share streams by seed index (common random numbers), so
comparisons between settings are paired by seed.

One Threefry block gives two 32-bit words, ``x0`` and ``x1``; a single draw takes
``x0`` (:func:`random_word`). The environment's uniforms are taken two per block
(:func:`env_uniforms`), because the block is the cost: 20 rounds on 8 lanes per AVX2
instruction, a large part of the stochastic grid's step. Taking the policy's second number
(below) or Dyna-Q's two planning draws from one block instead measured no faster, so those
keep a stream each (performance guide, "Appendix: measurements"). Streams, numbered here
once for every loop and learner:

* ``AGENT`` (0): the behaviour policy; epsilon-greedy takes the epsilon coin from bits
  31..8 and the random action from bits 7..0 (when the number of actions divides 256),
  a softmax policy its uniform; Double Q-learning its table coin from bit 0;
* ``ACTION`` (1): the random action when the number of actions does not divide 256;
* ``TIE`` (2): random tie-breaking;
* ``ENV`` (3) and up: the environment's uniforms, two per stream: uniforms ``2i`` and
  ``2i + 1`` are ``x0`` and ``x1`` of stream ``ENV + i`` (:func:`env_uniforms`);
* :func:`learner_stream` and up: the learner's own (Dyna-Q's planning draws), never
  overlapping the environment's;
* ``START`` (``2**31``) and up: the uniforms of a random start state
  (``Environment.n_start_uniforms > 0``), far above every learner's streams. The lane's
  episode ``e`` (0, 1, ... in the order it plays them) starts in the state drawn from
  ``(e, START + j)``: counted by episode rather than step, so that the step loop can
  draw the next episodes' starts ahead of time (at each flush) instead of at every step,
  the same in both loops. Environments with a fixed start draw nothing here.

``threefry2x32`` is the Threefry-2x32 block cipher with 20 rounds (Salmon et al.,
2011), bit-identical to :func:`jax.extend.random.threefry_2x32` (tested). It is
written here as plain unrolled ``uint32`` arithmetic because that lowers to a single
vectorised loop fusion on CPU, whereas the library primitive lowers to a rolled loop
that cannot fuse with the training step. It is not what bounds the loop: a cheaper
generator (measured as an upper bound, with other numbers) would gain little (performance
guide, "Appendix: measurements").
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

AGENT, ACTION, TIE, ENV = 0, 1, 2, 3
#: The j-th uniform of a random start state draws from stream START + j.
START = 1 << 31
#: The learners' streams start here, or after the environment's if it has more uniforms.
LEARNER_STREAM = 16


def learner_stream(n_env_uniforms: int) -> int:
    """First stream a learner may draw from, for an environment with ``n_env_uniforms``."""
    return max(LEARNER_STREAM, ENV + n_env_uniforms)


_ROTATIONS = ((13, 15, 26, 6), (17, 29, 16, 24))
_PARITY = np.uint32(0x1BD11BDA)
_INV_2_24 = np.float32(2.0**-24)
_TWO_PI = np.float32(2.0 * np.pi)


def _rotl(x: jax.Array, r: int) -> jax.Array:
    return (x << np.uint32(r)) | (x >> np.uint32(32 - r))


def threefry2x32(
    k0: jax.Array, k1: jax.Array, x0: jax.Array, x1: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """Threefry-2x32-20 of the counter ``(x0, x1)`` under key ``(k0, k1)``; uint32 in/out."""
    ks = (k0, k1, k0 ^ k1 ^ _PARITY)
    x0 = x0 + ks[0]
    x1 = x1 + ks[1]
    for i in range(5):
        for r in _ROTATIONS[i % 2]:
            x0 = x0 + x1
            x1 = _rotl(x1, r) ^ x0
        x0 = x0 + ks[(i + 1) % 3]
        x1 = x1 + ks[(i + 2) % 3] + np.uint32(i + 1)
    return x0, x1


def random_words(k0: jax.Array, k1: jax.Array, t: jax.Array,
                 stream: int | jax.Array) -> tuple[jax.Array, jax.Array]:
    """The two uint32 words ``(x0, x1)`` per lane of one block: global step ``t``,
    ``stream``."""
    t = jnp.broadcast_to(jnp.asarray(t, jnp.uint32), jnp.shape(k0))
    stream = jnp.broadcast_to(jnp.asarray(stream, jnp.uint32), jnp.shape(k0))
    return threefry2x32(k0, k1, t, stream)


def random_word(k0: jax.Array, k1: jax.Array, t: jax.Array, stream: int | jax.Array) -> jax.Array:
    """One uint32 word per lane (``x0``) for global step ``t`` and ``stream``."""
    return random_words(k0, k1, t, stream)[0]


def env_uniforms(k0: jax.Array, k1: jax.Array, t: jax.Array, n: int) -> tuple[jax.Array, ...]:
    """The environment's ``n`` uniforms per lane at step ``t``: two per block, uniforms
    ``2i`` and ``2i + 1`` from stream ``ENV + i``; the same in both loops."""
    words = [w for i in range(-(-n // 2)) for w in random_words(k0, k1, t, ENV + i)]
    return tuple(uniform24(w) for w in words[:n])


def uniform24(word: jax.Array) -> jax.Array:
    """Float32 in [0, 1) from the top 24 bits of ``word`` (exactly representable)."""
    return (word >> np.uint32(8)).astype(jnp.float32) * _INV_2_24


def lane_keys(seed: int, seed_index: np.ndarray) -> np.ndarray:
    """Keys ``fold_in(PRNGKey(seed), i)`` for each seed index, as uint32 [n, 2]."""
    root = jax.random.PRNGKey(seed)
    idx = jnp.asarray(seed_index, dtype=jnp.uint32)
    keys = jax.vmap(lambda i: jax.random.fold_in(root, i))(idx)
    return np.asarray(keys, dtype=np.uint32).reshape(-1, 2)


def normal_pair(x0: jax.Array, x1: jax.Array) -> tuple[jax.Array, jax.Array]:
    r"""Two independent standard normals from two uint32 words (Box-Muller).

    .. math:: Z_0 = \sqrt{-2\ln U_1}\cos(2\pi U_2),\quad Z_1 = \sqrt{-2\ln U_1}\sin(2\pi U_2)

    with ``U_1 = (top 24 bits of x0 + 1) / 2**24`` in (0, 1] (never 0, so the logarithm
    is finite) and ``U_2`` the top 24 bits of ``x1`` over ``2**24``. Float32; the radius
    is at most ``sqrt(2 * 24 ln 2) = 5.77``, so ``|Z|`` is truncated there (probability
    of a normal beyond it: 8e-9).
    """
    u1 = ((x0 >> np.uint32(8)) + np.uint32(1)).astype(jnp.float32) * _INV_2_24
    radius = jnp.sqrt(np.float32(-2.0) * jnp.log(u1))
    theta = _TWO_PI * uniform24(x1)
    return radius * jnp.cos(theta), radius * jnp.sin(theta)

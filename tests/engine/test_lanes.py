"""The step loops' per-lane bookkeeping: the bit set of the states seen."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxgrid.engine.lanes import count_visited, visit_bits

# derandomize: the same examples on every run; deadline=None: no wall-clock limit.
SETTINGS = settings(max_examples=25, deadline=None, derandomize=True)


@SETTINGS
@given(st.integers(1, 700), st.integers(1, 12), st.data())
def test_visit_bits_is_the_set_of_states_seen(n_states, n_steps, data):
    """OR-ing ``visit_bits`` of each step's states (where the mask lets them in) and
    counting gives, per lane, the number of distinct states added: Python's sets as the
    oracle, at sizes from one word to 22."""
    B = 8
    states = data.draw(st.lists(st.lists(st.integers(0, n_states - 1), min_size=B, max_size=B),
                                min_size=n_steps, max_size=n_steps))
    masks = data.draw(st.lists(st.lists(st.booleans(), min_size=B, max_size=B),
                               min_size=n_steps, max_size=n_steps))
    s = np.asarray(states, np.int32)
    m = np.asarray(masks, bool)
    bits = visit_bits(s[0], n_states)
    for t in range(1, n_steps):
        bits = bits | visit_bits(s[t], n_states, m[t])
    assert bits.shape == ((n_states + 31) // 32, B)
    want = [len({s[0, l]} | {s[t, l] for t in range(1, n_steps) if m[t, l]}) for l in range(B)]
    np.testing.assert_array_equal(count_visited(bits), want)
    words = np.asarray(bits)
    for l in range(B):  # and each state is its own bit
        seen = {i for i in range(n_states) if words[i // 32, l] >> (i % 32) & 1}
        assert seen == {s[0, l]} | {s[t, l] for t in range(1, n_steps) if m[t, l]}

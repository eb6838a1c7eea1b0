"""Blackjack as in Sutton & Barto (2018), Example 5.1, with its exact model.

The state space is the book's 200 decision states plus the player's naturals and three
terminal outcomes; the dealer's play after the player sticks is simulated card by card in
the sampled step and resolved exactly, as a distribution over final sums, in the model.
"""

from __future__ import annotations

from functools import cache
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxgrid.envs.base import Environment
from jaxgrid.validation import check_choice, check_int

STICK, HIT = 0, 1
#: Decision states ``(usable_ace * 10 + player_sum - 12) * 10 + dealer_showing - 1``.
N_DECISION = 200
#: The player's natural against each dealer card: ``NATURAL + dealer_showing - 1``.
NATURAL = 200
#: Terminal outcomes of a game (their reward is paid on entering them).
LOSE, DRAW, WIN = 210, 211, 212
N_STATES = 213
#: Cards the dealer may draw after the showing one (the face-down card included): the
#: longest dealer hand is an ace showing followed by ten more cards (counted by
#: :func:`dealer_draws_needed`, checked in the tests).
DEALER_DRAWS = 11
#: Cards the deal may take: the dealer's showing card, the player's two, and up to four
#: hits that bring the player's sum to 12 or more (2, 2, 2, 2, 2, 2 is the longest).
DEAL_DRAWS = 7
#: The start state of Example 5.4: player sum 13 with a usable ace, dealer showing a deuce.
EXAMPLE_5_4 = (1 * 10 + 13 - 12) * 10 + 2 - 1
STARTS = ("deal", "example_5_4", "uniform")


def card_probability(card: int) -> float:
    """Probability of drawing ``card`` (1 = ace, 10 = any ten-valued card) from an infinite
    deck: 1/13 for 1-9 and 4/13 for 10 (ten, jack, queen, king)."""
    return 4.0 / 13.0 if card == 10 else 1.0 / 13.0


def hand_value(hard: int, ace: bool) -> int:
    """The value of a hand whose cards sum to ``hard`` with aces as 1: one ace counts 11
    when that does not bust the hand (a *usable* ace)."""
    return hard + 10 if ace and hard + 10 <= 21 else hard


@cache
def dealer_final(hard: int, ace: bool) -> tuple[float, ...]:
    """Exact distribution of the dealer's final sum from a hand ``(hard, ace)``:
    probabilities of 17, 18, 19, 20, 21 and bust (index 5), the dealer hitting while the
    hand's value (:func:`hand_value`) is below 17 and sticking on every value from 17,
    soft 17 included."""
    value = hand_value(hard, ace)
    if value >= 17:
        out = [0.0] * 6
        out[min(value, 22) - 17] = 1.0
        return tuple(out)
    dist = np.zeros(6)
    for c in range(1, 11):
        dist += card_probability(c) * np.asarray(dealer_final(hard + c, ace or c == 1))
    return tuple(float(x) for x in dist)


def dealer_draws_needed(hard: int, ace: bool) -> int:
    """The most cards a dealer holding ``(hard, ace)`` can still draw (exhaustive)."""
    if hand_value(hard, ace) >= 17:
        return 0
    return 1 + max(dealer_draws_needed(hard + c, ace or c == 1) for c in range(1, 11))


def state_index(player_sum: int, dealer_showing: int, usable_ace: bool) -> int:
    """The decision state of player sum 12-21, dealer card 1-10 (1 = ace) and usable ace."""
    if not (12 <= player_sum <= 21 and 1 <= dealer_showing <= 10):
        raise ValueError(f"player_sum must be in 12..21 and dealer_showing in 1..10, got "
                         f"{player_sum} and {dealer_showing}")
    return (int(bool(usable_ace)) * 10 + player_sum - 12) * 10 + dealer_showing - 1


def decode(s: int) -> tuple[int, int, bool]:
    """``(player_sum, dealer_showing, usable_ace)`` of a decision state (inverse of
    :func:`state_index`); a natural decodes as ``(21, dealer_showing, True)``."""
    if NATURAL <= s < NATURAL + 10:
        return 21, s - NATURAL + 1, True
    if not 0 <= s < N_DECISION:
        raise ValueError(f"s must be a decision state 0..{N_DECISION - 1} or a natural "
                         f"{NATURAL}..{NATURAL + 9}, got {s}")
    return 12 + (s % 100) // 10, s % 10 + 1, s >= 100


def decision_grid(x: Any) -> np.ndarray:
    """Values (or actions) of the 200 decision states as the book's grids:
    ``x[..., :200]`` reshaped to ``[..., 2, 10, 10]``, indexed ``[usable_ace, player_sum -
    12, dealer_showing - 1]`` (the panels of Figures 5.1 and 5.2)."""
    x = np.asarray(x)
    if x.shape[-1:] != (N_STATES,):
        raise ValueError(f"x must have a last axis of {N_STATES} states, got shape {x.shape}")
    return x[..., :N_DECISION].reshape(*x.shape[:-1], 2, 10, 10)


@cache
def _player_dealt(hard: int, ace: bool) -> tuple[tuple[int, bool, float], ...]:
    """``(sum, usable, probability)`` of the player's hand after hitting from ``(hard,
    ace)`` until its value is 12 or more (the book's "always hit below 12")."""
    value = hand_value(hard, ace)
    if value >= 12:
        return ((value, value != hard, 1.0),)
    acc: dict[tuple[int, bool], float] = {}
    for c in range(1, 11):
        for total, usable, p in _player_dealt(hard + c, ace or c == 1):
            acc[(total, usable)] = acc.get((total, usable), 0.0) + card_probability(c) * p
    return tuple((t, u, p) for (t, u), p in sorted(acc.items()))


def deal_distribution() -> np.ndarray:
    """Exact distribution ``[213]`` of the dealt start state: two cards to the player
    (an ace and a ten-card is a natural), hits until the sum is 12 or more, and the
    dealer's showing card, all independent draws from the infinite deck."""
    probs = np.zeros(N_STATES)
    for d in range(1, 11):
        pd = card_probability(d)
        for c1 in range(1, 11):
            for c2 in range(1, 11):
                p = pd * card_probability(c1) * card_probability(c2)
                if {c1, c2} == {1, 10}:
                    probs[NATURAL + d - 1] += p
                    continue
                for total, usable, q in _player_dealt(c1 + c2, 1 in (c1, c2)):
                    probs[state_index(total, d, usable)] += p * q
    return probs


def _card(u: Any) -> Any:
    """A card from a 24-bit uniform: rank ``floor(13 k / 2**24)`` of its integer ``k``
    (exact integer arithmetic, so each rank has probability 1/13 to within 2**-24), ranks
    10-13 all worth 10."""
    k = (u * np.float32(1 << 24)).astype(jnp.int32)
    return jnp.minimum(((k * 13) >> 24) + 1, 10)


def _value(hard: Any, ace: Any) -> Any:
    return jnp.where(ace & (hard + 10 <= 21), hard + 10, hard)


class Blackjack(Environment):
    """Blackjack of Sutton & Barto (2018), Example 5.1, with an infinite deck.

    Cards 1-10 are drawn independently, 10 with probability 4/13 (ten, jack, queen, king)
    and each other with 1/13; an ace counts 11 when that does not bust the hand (it is
    then *usable*), else 1. Actions 0 = stick, 1 = hit; rewards are +1 (win), 0 (draw)
    and -1 (lose) at the end of the game and 0 before; no discount (use ``gamma = 1``).

    States (213): the decision states ``(usable_ace * 10 + player_sum - 12) * 10 +
    dealer_showing - 1`` (0-199, player sum 12-21, dealer card 1-10 with 1 = ace; see
    :func:`state_index`, :func:`decode`), the player's naturals against dealer card ``d``
    (``200 + d - 1``), and the terminal outcomes lose (210), draw (211) and win (212).

    * The player hits until bust (> 21, lose) or stick. A hand below 12 is always hit (a
      hit cannot bust it), so the deal does it: the player gets two cards and hits until
      the sum is 12 or more, which gives the book's 200 states.
    * On stick the dealer, showing one card, draws the face-down card and hits while the
      hand is below 17, sticking on every sum of 17 or more *including soft 17*. Dealer
      bust: win; else the sum closer to 21 wins, equal sums draw.
    * A natural (ace and ten-card as the player's first two cards) wins unless the dealer
      also has one (the face-down card completes ace and ten-card): a draw. It has its own
      state, in which the player has no decision: both actions end the game. As in the
      book, only the player's natural is checked: without one the player plays on, and a
      dealer's natural counts as a sum of 21 (a player's 21 of three or more cards against
      it is a draw).

    ``start``: ``"deal"`` (the default: the dealt hands above, drawn from seven uniforms;
    :func:`deal_distribution`), ``"example_5_4"`` (the fixed state of Example 5.4, player
    sum 13 with a usable ace, dealer showing 2), or ``"uniform"`` (exploring starts of
    Example 5.3: uniform over the 200 decision states, no naturals).

    The sampled step takes 11 uniforms (the dealer's face-down card and up to ten hits,
    the longest dealer hand; a hit uses the first one) and simulates the cards; the
    exact model resolves the dealer's play by recursion (:func:`dealer_final`). Terminal
    states are absorbing with reward 0.
    """

    name = "blackjack"
    n_uniforms = DEALER_DRAWS
    action_glyphs = ("S", "H")

    def __init__(self, start: str = "deal") -> None:
        check_choice("start", start, STARTS)
        self.start = start
        self.n_states = N_STATES
        self.n_actions = 2
        self.start_state = EXAMPLE_5_4 if start == "example_5_4" else None
        self.n_start_uniforms = {"deal": DEAL_DRAWS, "example_5_4": 0, "uniform": 1}[start]

    # --- start ---------------------------------------------------------------------
    def initial_state(self, u, params):
        if self.start == "example_5_4":
            return super().initial_state(u, params)
        if self.start == "uniform":
            k = (u[0] * np.float32(1 << 24)).astype(jnp.int32)
            return (k * 25) >> 21  # floor(200 u) = floor(25 k / 2**21), exact in int32
        d, c1, c2 = _card(u[0]), _card(u[1]), _card(u[2])
        hard, ace = c1 + c2, (c1 == 1) | (c2 == 1)
        for j in range(3, DEAL_DRAWS):  # always hit below 12
            c = _card(u[j])
            draw = _value(hard, ace) < 12
            hard = jnp.where(draw, hard + c, hard)
            ace = ace | (draw & (c == 1))
        value = _value(hard, ace)
        usable = (value != hard).astype(jnp.int32)
        s = (usable * 10 + value - 12) * 10 + d - 1
        natural = ((c1 == 1) & (c2 == 10)) | ((c1 == 10) & (c2 == 1))
        return jnp.where(natural, NATURAL + d - 1, s).astype(jnp.int32)

    def start_distribution(self, params=None) -> np.ndarray:
        if self.start == "deal":
            return deal_distribution()
        probs = np.zeros(N_STATES)
        if self.start == "uniform":
            probs[:N_DECISION] = 1.0 / N_DECISION
        else:
            probs[EXAMPLE_5_4] = 1.0
        return probs

    # --- dynamics ------------------------------------------------------------------
    def transition(self, s, a, u, params):
        s = jnp.asarray(s, jnp.int32)
        natural = (s >= NATURAL) & (s < LOSE)
        usable = s >= 100
        total = 12 + _rem(s, 100) // 10
        d = jnp.where(natural, s - NATURAL + 1, _rem(s, 10) + 1)
        # hit: one card; a usable ace turns into 1 rather than bust
        hard = jnp.where(usable, total - 10, total) + _card(u[0])
        after = _value(hard, usable)
        hit = jnp.where(after > 21, LOSE, (jnp.where(after != hard, 1, 0) * 10 + after - 12)
                        * 10 + d - 1)
        # stick: the dealer draws while below 17 (unrolled over the longest hand)
        dhard, dace = d, d == 1
        for j in range(DEALER_DRAWS):
            c = _card(u[j])
            draw = _value(dhard, dace) < 17
            dhard = jnp.where(draw, dhard + c, dhard)
            dace = dace | (draw & (c == 1))
        dealer = _value(dhard, dace)
        stick = jnp.where((dealer > 21) | (dealer < total), WIN,
                          jnp.where(dealer == total, DRAW, LOSE))
        hole = _card(u[0])  # the face-down card (hit and stick are exclusive: u[0] serves both)
        dealer_natural = ((d == 1) & (hole == 10)) | ((d == 10) & (hole == 1))
        s2 = jnp.where(a == HIT, hit, stick)
        s2 = jnp.where(natural, jnp.where(dealer_natural, DRAW, WIN), s2)
        s2 = jnp.where(s >= LOSE, s, s2)  # terminal states are absorbing
        return s2.astype(jnp.int32), jnp.zeros_like(s2, jnp.int32)

    def reward(self, s, a, s2, event, params):
        r = jnp.where(s2 == WIN, 1.0, jnp.where(s2 == LOSE, -1.0, 0.0))
        return jnp.where(self.is_terminal(s, params), 0.0, r).astype(jnp.float32)

    def is_terminal(self, s, params):
        return jnp.asarray(s) >= LOSE

    def terminal_mask(self) -> np.ndarray:
        return np.arange(N_STATES) >= LOSE

    def outcomes(self, s, a, params):
        if s >= NATURAL:
            d = s - NATURAL + 1
            p_tie = {1: card_probability(10), 10: card_probability(1)}.get(d, 0.0)
            return [(p_tie, DRAW, 0.0), (1.0 - p_tie, WIN, 1.0)]
        total, d, usable = decode(s)
        if a == STICK:
            dist = dealer_final(d, d == 1)
            win = dist[5] + sum(dist[i] for i in range(5) if 17 + i < total)
            draw = sum(dist[i] for i in range(5) if 17 + i == total)
            lose = sum(dist[i] for i in range(5) if 17 + i > total)
            return [(p, s2, r) for p, s2, r in
                    ((win, WIN, 1.0), (draw, DRAW, 0.0), (lose, LOSE, -1.0)) if p > 0]
        out = []
        for c in range(1, 11):
            hard = total - 10 * usable + c
            value = hand_value(hard, usable)
            if value > 21:
                out.append((card_probability(c), LOSE, -1.0))
            else:
                out.append((card_probability(c), state_index(value, d, value != hard), 0.0))
        return out

    # --- policies ------------------------------------------------------------------
    def stick_policy(self, threshold: int = 20) -> np.ndarray:
        """The policy ``[213, 2]`` that sticks on sums ``>= threshold`` (12..22; 22 always
        hits) and hits below: Example 5.1's policy is ``threshold=20``. Naturals stick
        (either action ends them), and so do terminal rows (they are not used)."""
        threshold = check_int("threshold", threshold, minimum=12)
        if threshold > 22:
            raise ValueError(f"threshold must be an integer in 12..22, got {threshold}")
        pi = np.zeros((N_STATES, 2))
        for s in range(N_DECISION):
            pi[s, HIT if decode(s)[0] < threshold else STICK] = 1.0
        pi[N_DECISION:, STICK] = 1.0
        return pi

    def __repr__(self) -> str:
        return f"Blackjack(start={self.start!r})"


def _rem(x: Any, n: int) -> Any:
    """``x % n`` of non-negative int32 ``x`` (the truncating remainder is exact here)."""
    return jax.lax.rem(x, jnp.int32(n))

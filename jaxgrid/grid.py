"""The sweep grid of a training call: its axes, their labels and each setting's values.

Every *sweep* setting (:mod:`jaxgrid.config`) given as a list becomes an axis, in the
order ``alpha``, ``gamma``, ``epsilon``, the ``env_params`` keys, then the learner's
hyperparameters; a single value is no axis. A *setting* is one point of the grid (C
order over the axes); :meth:`SweepGrid.setting_arrays` gives the per-setting value of
every sweep setting, which the lanes of that setting receive.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import numpy as np

from jaxgrid import config
from jaxgrid.schedules import Schedule, as_schedule
from jaxgrid.validation import as_sweep_list, check_env_params, suggest


class SweepGrid:
    """The grid of a call, built and validated on the host.

    ``hyperparams`` maps each of the learner's :class:`~jaxgrid.learners.Hyperparam` to
    the value given (``None``: its default).
    """

    def __init__(self, env: Any, *, alpha: Any, gamma: Any, epsilon: Any, n_episodes: int,
                 env_params: dict[str, Any] | None, hyperparams: dict[Any, Any]) -> None:
        self.env = env
        self.axes: list[str] = []
        self.coords: dict[str, list[Any]] = {}
        #: name -> (values, dtype of the per-lane array, labels of the values)
        self.columns: dict[str, tuple[list[Any], Any]] = {}
        for name, raw in (("alpha", alpha), ("gamma", gamma)):
            check = config.BY_NAME[name].check
            values, swept = as_sweep_list(name, raw)
            self._add(name, [check(_item(name, i, swept), v) for i, v in enumerate(values)],
                      swept, np.float32)
        self._epsilon(epsilon, n_episodes)
        self.param_settings: dict[str, list[np.ndarray]] = {}
        for key, raw in dict(env_params or {}).items():
            self._env_param(key, raw)
        self.hyperparams = {}
        for h, raw in hyperparams.items():
            values, swept = as_sweep_list(h.name, h.default if raw is None else raw)
            checked = [h.check(_item(h.name, i, swept), v) for i, v in enumerate(values)]
            self.hyperparams[h.name] = h
            index = [h.choices.index(v) for v in checked] if h.choices else checked
            self._add(h.name, index, swept, h.lane_dtype, labels=checked)
        self.axes = tuple(self.axes)
        self.shape = tuple(len(self.coords[a]) for a in self.axes)

    # --- building ---------------------------------------------------------------------
    def _add(self, name: str, values: list[Any], swept: bool, dtype: Any,
             labels: list[Any] | None = None) -> None:
        self.columns[name] = (values, dtype)
        if swept:
            self.axes.append(name)
            self.coords[name] = list(values if labels is None else labels)

    def _epsilon(self, epsilon: Any, n_episodes: int) -> None:
        if isinstance(epsilon, list | tuple):
            if not epsilon:
                raise ValueError("epsilon sweep list is empty; give at least one value")
            schedules, swept = [as_schedule(e) for e in epsilon], True
        else:
            schedules, swept = [as_schedule(epsilon)], False
        self.eps_table = np.stack([_schedule_table(s, n_episodes) for s in schedules])
        self.schedules = schedules
        self._add("epsilon", list(range(len(schedules))), swept, np.int32,
                  labels=[_schedule_coord(s) for s in schedules])

    def _env_param(self, key: str, raw: Any) -> None:
        env = self.env
        if key not in env.param_names():
            check_env_params(env, {key: None})  # raises with a did-you-mean hint
        if key in getattr(env, "instance_fields", ()):
            raise ValueError(
                f"env_params[{key!r}]: {env!r} draws {key} anew for every run "
                f"(instance_params), so it cannot be set or swept; every run's {key} is "
                "env.instance(seed, run)")
        options, swept = _param_options(key, raw, env.param_shape(key))
        checked = []
        for i, v in enumerate(options):
            try:
                params = check_env_params(env, {key: v})
            except (ValueError, TypeError) as err:
                where = f" (sweep item {i})" if swept else ""
                raise type(err)(f"{err}{where}") from None
            checked.append(np.asarray(getattr(params, key)))
        self.param_settings[key] = checked
        self._add(key, checked, swept, None, labels=[coordinate(v) for v in checked])

    # --- reading ----------------------------------------------------------------------
    @property
    def n_settings(self) -> int:
        return int(np.prod(self.shape, dtype=np.int64)) if self.shape else 1

    def value(self, name: str) -> Any:
        """The setting's value(s) as recorded: the list of labels on an axis, else one."""
        if name in self.axes:
            return list(self.coords[name])
        values, _ = self.columns[name]
        if name in self.hyperparams and self.hyperparams[name].choices:
            return self.hyperparams[name].choices[values[0]]
        return values[0]

    def setting_arrays(self) -> dict[str, np.ndarray]:
        """Per-setting values (flattened grid, C order) of every sweep setting."""
        names = list(self.columns)
        choices = [range(len(self.columns[n][0])) if n in self.axes else [0] for n in names]
        combos = np.asarray(list(itertools.product(*choices)), np.int64).reshape(-1, len(names))
        out: dict[str, np.ndarray] = {}
        for j, n in enumerate(names):
            values, dtype = self.columns[n]
            picked = [values[i] for i in combos[:, j]]
            out[n] = np.stack(picked) if dtype is None else np.asarray(picked, dtype)
        return out

    def describe(self, index: int) -> str:
        if not self.axes:
            return "the only setting"
        combo = np.unravel_index(index, self.shape)
        return ", ".join(f"{a}={self.coords[a][i]}" for a, i in zip(self.axes, combo, strict=True))


def _item(name: str, i: int, swept: bool) -> str:
    return f"{name}[{i}]" if swept else name


def _schedule_table(s: Schedule, n_episodes: int) -> np.ndarray:
    values = s.values(n_episodes)
    bad = np.flatnonzero(~((values >= 0) & (values <= 1)))
    if bad.size:
        raise ValueError(
            f"epsilon schedule {s} gives {values[bad[0]]!r} at episode {bad[0]}; "
            "epsilon must be in [0, 1]"
        )
    return values


def _schedule_coord(s: Schedule) -> Any:
    try:
        return float(s.label)
    except ValueError:
        return s.label


def coordinate(v: np.ndarray) -> Any:
    """A label for one setting: float32 values print as the shortest decimal (0.8, not
    0.800000011920929)."""
    if v.ndim == 0:
        if np.issubdtype(v.dtype, np.floating):
            return float(np.format_float_positional(v[()], unique=True, trim="-"))
        return v.item()
    return tuple(coordinate(x) for x in v)


def _param_options(key: str, raw: Any, shape: tuple[int, ...]) -> tuple[list[Any], bool]:
    arr = np.asarray(raw) if not isinstance(raw, list | tuple) else None
    if shape == ():
        return as_sweep_list(f"env_params[{key!r}]", raw)
    # Vector-valued field: one setting has `shape`, a sweep is a list of such arrays.
    if arr is not None and arr.shape == shape:
        return [arr], False
    if isinstance(raw, list | tuple) and raw and np.asarray(raw[0]).shape == shape:
        return list(raw), True
    if isinstance(raw, list | tuple) and not raw:
        raise ValueError(f"env_params[{key!r}] sweep list is empty; give at least one value")
    if isinstance(raw, list | tuple) and np.asarray(raw).shape == shape:
        return [np.asarray(raw)], False
    got = np.shape(raw)
    raise ValueError(
        f"env_params[{key!r}] must have shape {shape} (or be a list of such arrays), got shape "
        f"{got}"
    )


class StudyParam(NamedTuple):
    """A hyperparameter of a study's grid (:func:`product_grid`): its name, default,
    ``check(label, value) -> value`` and the dtype of its settings' array."""

    name: str
    default: Any
    check: Callable[[str, Any], Any]
    dtype: Any = np.float32


def product_grid(learner: str, names: tuple[str, ...], params: Sequence[StudyParam],
                 given: dict[str, Any], unused: Any = None
                 ) -> tuple[list[str], dict[str, list[Any]], dict[str, np.ndarray]]:
    """``(axes, coords, settings)`` of the hyperparameters ``given`` to a study's
    ``learner`` (whose own are ``names``): a list is a sweep axis, in the order of
    ``params``; ``settings[name]`` holds every combination's value, C order over the axes.
    The learner's other parameters hold ``unused`` (default: their defaults). Raises
    ``TypeError`` naming a key that is not the learner's, ``ValueError`` from a check."""
    for key in given:
        if key not in names:
            raise TypeError(f"unexpected hyperparameter {key!r} for learner {learner!r}"
                            f"{suggest(key, names)}; it takes {', '.join(map(repr, names))}")
    axes, coords, values = [], {}, {}
    for p in params:
        held = p.default if unused is None or p.name in names else unused
        raw, swept = as_sweep_list(p.name, given.get(p.name, held))
        values[p.name] = [p.check(f"{p.name}[{i}]" if swept else p.name, v)
                          for i, v in enumerate(raw)]
        if swept:
            axes.append(p.name)
            integer = np.issubdtype(p.dtype, np.integer)
            coords[p.name] = [v if integer else coordinate(np.float32(v))
                              for v in values[p.name]]
    combos = list(itertools.product(*(range(len(values[p.name])) for p in params)))
    settings = {p.name: np.asarray([values[p.name][c[j]] for c in combos], p.dtype)
                for j, p in enumerate(params)}
    return axes, coords, settings

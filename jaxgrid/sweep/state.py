"""The state of an adaptive run: its file ``adaptive.json``, and the
:class:`AdaptiveResult` it describes.

The state holds every finished round's per-seed statistics, statuses and records
(:func:`jaxgrid.sweep.rule.decide_round`), with the run's arguments; it is written after
each round, atomically (:func:`write_state`), so that a rerun with the same arguments
resumes after the last finished round (:func:`initial_state`).
"""

from __future__ import annotations

import dataclasses
import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from jaxgrid.sweep.rule import ACTIVE, guarantee_text, setting_level

#: Name of the state file in an adaptive run's folder.
STATE = "adaptive.json"
#: The ``format`` of a state file.
FORMAT = "jaxgrid-adaptive-1"


@dataclasses.dataclass
class AdaptiveResult:
    """What :func:`~jaxgrid.sweep.adaptive.run_adaptive` decided, per setting (flattened
    grid, C order).

    ``labels[i]`` describes setting ``i`` (``coordinates[i]`` as a dict), ``seeds_used[i]``
    the seeds it trained, ``estimate[i]`` the mean of its per-seed statistics and
    ``lo[i], hi[i]`` its confidence sequence at the end (simultaneous over the settings:
    each at level ``1 - (1 - level) / n_settings``), ``decision[i]`` one of ``'best'``,
    ``'eliminated after round k'``, ``'ranked r of K after round k'``,
    ``'halfwidth reached after round k'`` or ``'budget exhausted'``; ``statistics[i]`` its
    per-seed statistics (seed ``0, 1, ...``), ``bounds[i]`` the range they were known to lie
    in.  ``history`` has one record per round; ``guarantee`` says what holds, in words.
    """

    rule: str
    level: float
    axes: tuple[str, ...]
    coordinates: list[dict[str, Any]]
    labels: list[str]
    seeds_used: np.ndarray
    estimate: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    decision: list[str]
    statistics: list[np.ndarray]
    bounds: np.ndarray
    history: list[dict[str, Any]]
    guarantee: str
    max_seeds: int
    round_seeds: int
    statistic: str
    method: str = "eb"
    unit: str = "seeds"  # what a replicate is called: seeds (training), runs (prediction)

    @property
    def n_settings(self) -> int:
        return len(self.labels)

    @property
    def best(self) -> int | None:
        """Index of the setting decided best (``decide='best'``), else ``None``."""
        return next((i for i, d in enumerate(self.decision) if d == "best"), None)

    @property
    def total_seeds(self) -> int:
        return int(self.seeds_used.sum())

    @property
    def setting_level(self) -> float:
        """Level of each setting's confidence sequence
        (:func:`~jaxgrid.sweep.rule.setting_level` of ``level`` over the settings), the
        level its ``lo, hi`` have."""
        return setting_level(self.level, self.n_settings)


#: What each statistic of an adaptive run is, in words (``{last}``: its argument).
STATISTIC_TEXT = {
    "final_return": "final return (a seed's mean over its last {last} episodes)",
    "greedy_value": "greedy value (the exact expected return of a seed's final greedy policy)",
    "area": "area RMS error (a run's mean RMS error after episodes 1 to E)",
    "final": "final RMS error (a run's RMS error after its last episode)",
}


def write_state(path: Path, state: dict[str, Any]) -> None:
    """Write ``state`` to ``path`` atomically: to a temporary file in the same folder,
    flushed to disk, then renamed over ``path`` (a reader sees the old state or the new
    one, never a part; a failed write leaves no temporary file)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".adaptive-", suffix=".json", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(state, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def read_state(out_dir: str | os.PathLike) -> dict[str, Any]:
    """The state of the adaptive run in ``out_dir`` (its ``adaptive.json``)."""
    path = Path(out_dir) / STATE
    with open(path) as f:
        state = json.load(f)
    if state.get("format") != FORMAT:
        raise ValueError(f"{path} is not a jaxgrid adaptive state file (format "
                         f"{state.get('format')!r}, expected {FORMAT!r})")
    return state


def jsonable(x: Any) -> Any:
    """``x`` as JSON gives it back: arrays as lists, tuples as lists, anything else that
    JSON cannot hold as its ``repr``."""
    return json.loads(json.dumps(x, default=lambda o: o.tolist() if hasattr(o, "tolist")
                                 else repr(o)))


def initial_state(path: Path | None, arguments: dict[str, Any], plan: Any) -> dict[str, Any]:
    """The state to go on from: the one in ``path`` (a resumed run, which must have the
    same arguments) or a fresh one."""
    if path is None or not path.exists():
        K = plan.grid.n_settings
        return {"format": FORMAT, "arguments": arguments,
                "stats": [[] for _ in range(K)], "status": [ACTIVE] * K,
                "history": [], "separated": {}, "axes": list(plan.grid.axes),
                "coords": jsonable(plan.grid.coords)}
    state = read_state(path.parent)
    if state["arguments"] != arguments:
        diff = sorted(k for k in set(arguments) | set(state["arguments"])
                      if arguments.get(k) != state["arguments"].get(k))
        raise ValueError(
            f"{path} holds an adaptive run with other arguments (differing: "
            f"{', '.join(diff)}); rerun with the same arguments to resume it, or use "
            "another out_dir")
    return state


def result_from_state(state: dict[str, Any], plan: Any = None) -> AdaptiveResult:
    """The :class:`AdaptiveResult` of a state (:func:`read_state`); ``plan`` gives the
    settings' labels (without it they come from the recorded configuration)."""
    args = state["arguments"]
    stats = [np.asarray(s, np.float64) for s in state["stats"]]
    K = len(stats)
    if plan is not None:
        axes, coords = tuple(plan.grid.axes), jsonable(plan.grid.coords)
    else:
        axes, coords = tuple(state["axes"]), state["coords"]
    shape = tuple(len(coords[a]) for a in axes)
    coordinates = []
    for i in range(K):
        combo = np.unravel_index(i, shape) if axes else ()
        coordinates.append({a: coords[a][int(j)] for a, j in zip(axes, combo, strict=True)})
    labels = [", ".join(f"{a}={v}" for a, v in c.items()) or "the only setting"
              for c in coordinates]
    last_record = state["history"][-1] if state["history"] else None
    lo = np.array(last_record["lo"]) if last_record else np.full(K, np.nan)
    hi = np.array(last_record["hi"]) if last_record else np.full(K, np.nan)
    est = np.array(last_record["estimate"]) if last_record else np.full(K, np.nan)
    rule, level = args["rule"], args["level"]
    statistic = STATISTIC_TEXT.get(args.get("statistic", "final_return"), "").format(**args)
    lower = bool(args.get("lower_is_better", False))
    return AdaptiveResult(
        rule=rule, level=level, axes=axes, coordinates=coordinates, labels=labels,
        seeds_used=np.array([len(s) for s in stats], np.int64), estimate=est, lo=lo, hi=hi,
        decision=list(state["status"]), statistics=stats,
        bounds=np.asarray(args["bounds"], np.float64), history=list(state["history"]),
        guarantee=guarantee_text(rule, level, K, args["halfwidth"], statistic,
                                 lower_is_better=lower),
        max_seeds=args["max_seeds"], round_seeds=args["round_seeds"], statistic=statistic,
        method=args.get("method", "eb"), unit=args.get("unit", "seeds"))

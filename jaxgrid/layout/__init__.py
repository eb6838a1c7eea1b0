"""How per-lane arrays are stored inside a block of lanes: the floor below the learners.

:mod:`jaxgrid.layout.tables` is :class:`~jaxgrid.layout.tables.Table`, the table type a
learner reads and writes (its storage, lane-minor or lane-first, chosen by the engine's
strategy); :mod:`jaxgrid.layout.fusion` is the fusion barrier that the learner's context
places between phases. Neither imports anything else of jaxgrid, so the learners
(definitions) and the engine (which runs them) both stand on this floor.
"""

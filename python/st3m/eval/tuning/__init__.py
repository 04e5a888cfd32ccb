"""Tuners and sweeps: the applications that choose the controllers' numbers.

Each writes its results as data with their provenance: the PID gains to
``control/pid_gains.toml`` (:mod:`~st3m.eval.tuning.pid`), the ST3M planner
and wrapper sweeps to records in ``docs/tuning/``
(:mod:`~st3m.eval.tuning.planner`, :mod:`~st3m.eval.tuning.sweeps`,
:mod:`~st3m.eval.tuning.record`). ``docs/tuning.md`` is the index.
"""

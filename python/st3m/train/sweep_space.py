"""What ``st3m sweep`` varies: TrainConfig fields parsed from ``field=value`` text and checked up front.

A sweep's space is plain data (:class:`SweepSpace`), built from the command line
and checked before Ray starts, so a typo costs one line of error, not a cluster's
worth of failed trials:

* ``fixed``: ``--set field=value``, the same in every trial;
* ``grid``: ``--grid field=a,b,c`` (and ``--seeds N``: ``seed`` = 0 .. N-1), every combination;
* ``choice``: ``--choice field=a,b,c``, one value drawn per trial;
* ``ranges``: ``--uniform field=lo:hi`` and ``--loguniform field=lo:hi`` (int fields draw integers,
  ``hi`` included).

Values are typed by the TrainConfig field (int, float, bool, str), and every value a trial can get
(each grid and choice value, both ends of a range) is checked against the limits training itself
needs (:func:`check_config`).
"""

from __future__ import annotations

import math
import typing
from dataclasses import dataclass, field, fields, replace
from typing import Any

from st3m.errors import St3mError
from st3m.train.run import TrainConfig

__all__ = ["SweepSpace", "parse_assignment", "parse_range", "check_config", "field_types", "make_space"]

RANGE_KINDS = ("uniform", "loguniform")
_TRUE = {"1", "true", "yes", "on"}
_FALSE = {"0", "false", "no", "off"}


def field_types() -> dict[str, type]:
    """TrainConfig's fields and their types (int, float, bool or str)."""
    hints = typing.get_type_hints(TrainConfig)
    return {f.name: hints[f.name] for f in fields(TrainConfig)}


def _field(name: str) -> type:
    types = field_types()
    if name not in types:
        raise St3mError(f"unknown TrainConfig field {name!r}; use one of {', '.join(types)}")
    return types[name]


def _value(name: str, text: str) -> Any:
    """``text`` as a value of TrainConfig field ``name`` (``1e6`` is accepted for an int field)."""
    kind = _field(name)
    t = text.strip()
    try:
        if kind is bool:
            if t.lower() in _TRUE | _FALSE:
                return t.lower() in _TRUE
            raise ValueError
        if kind is int:
            try:
                return int(t)
            except ValueError:
                f = float(t)
                if not f.is_integer():
                    raise
                return int(f)
        if kind is float:
            v = float(t)
            if not math.isfinite(v):
                raise ValueError
            return v
    except ValueError:
        raise St3mError(
            f"{name} is a TrainConfig {kind.__name__} field; {text!r} is not one (e.g. {name}="
            f"{getattr(TrainConfig(), name)!r})"
        ) from None
    if not t:
        raise St3mError(f"{name} needs a value, e.g. {name}={getattr(TrainConfig(), name)!r}")
    return t


def parse_assignment(text: str, many: bool = True) -> tuple[str, list[Any]]:
    """``"field=a,b,c"`` -> ``(field, [a, b, c])`` typed by the field; ``many=False``: one value."""
    name, eq, rest = text.partition("=")
    name = name.strip()
    if not eq or not name:
        raise St3mError(f"expected field=value, e.g. learning_rate=5e-4; got {text!r}")
    _field(name)
    parts = rest.split(",") if many else [rest]
    vals = [_value(name, p) for p in parts]
    if not vals:
        raise St3mError(f"{name} needs at least one value; got {text!r}")
    return name, vals


def parse_range(text: str, kind: str) -> tuple[str, tuple[str, Any, Any]]:
    """``"field=lo:hi"`` -> ``(field, (kind, lo, hi))`` for a numeric field; ``kind`` in
    :data:`RANGE_KINDS`."""
    name, eq, rest = text.partition("=")
    name = name.strip()
    lo_t, colon, hi_t = rest.partition(":")
    if not eq or not colon or not name:
        raise St3mError(f"expected field=lo:hi for --{kind}, e.g. learning_rate=1e-4:1e-3; got {text!r}")
    ftype = _field(name)
    if ftype not in (int, float):
        raise St3mError(f"--{kind} needs a numeric field; {name} is a {ftype.__name__}: use --grid/--choice")
    lo, hi = _value(name, lo_t), _value(name, hi_t)
    if not lo < hi:
        raise St3mError(f"--{kind} {name}: lo must be below hi; got {text!r}")
    if kind == "loguniform" and lo <= 0:
        raise St3mError(f"--loguniform {name}: lo must be > 0; got {text!r}")
    return name, (kind, lo, hi)


def check_config(cfg: TrainConfig) -> None:
    """Refuse (St3mError, one line) a TrainConfig training cannot run; loads its vehicle file."""
    from st3m.sim.params import load_vehicle
    from st3m.train.policy import policy_kwargs

    at_least_one = ("timesteps", "n_envs", "n_steps", "batch_size", "n_epochs", "max_steps",
                    "cruise_max_steps", "window", "torch_threads")  # fmt: skip
    for name in at_least_one:
        if getattr(cfg, name) < 1:
            raise St3mError(f"{name} must be >= 1, got {getattr(cfg, name)!r}")
    positive = ("learning_rate", "clip_range", "reward_scale")
    for name in positive:
        if not getattr(cfg, name) > 0:
            raise St3mError(f"{name} must be > 0, got {getattr(cfg, name)!r}")
    if cfg.learning_rate_final < 0 or cfg.ent_coef < 0 or cfg.k_max < 0 or cfg.checkpoint_every < 0:
        raise St3mError("learning_rate_final, ent_coef, k_max and checkpoint_every must be >= 0")
    for name in ("gamma", "gae_lambda", "threshold_fraction"):
        if not 0 < getattr(cfg, name) <= 1:
            raise St3mError(f"{name} must be in (0, 1], got {getattr(cfg, name)!r}")
    policy_kwargs(cfg.tanh_kernel)
    load_vehicle(cfg.vehicle)


@dataclass(frozen=True)
class SweepSpace:
    """The TrainConfig fields a sweep sets or varies (the module docstring)."""

    fixed: dict[str, Any] = field(default_factory=dict)
    grid: dict[str, list[Any]] = field(default_factory=dict)
    choice: dict[str, list[Any]] = field(default_factory=dict)
    ranges: dict[str, tuple[str, Any, Any]] = field(default_factory=dict)

    def varied(self) -> list[str]:
        """The fields that differ between trials, in order."""
        return [*self.grid, *self.choice, *self.ranges]

    def n_grid(self) -> int:
        """Grid points (trials per sample)."""
        return math.prod(len(v) for v in self.grid.values())

    def check(self) -> TrainConfig:
        """Check every value a trial can get (on top of the fixed ones); returns the fixed config."""
        seen: dict[str, str] = {}
        for where, names in (("--set", self.fixed), ("--grid", self.grid), ("--choice", self.choice),
                             ("--uniform/--loguniform", self.ranges)):  # fmt: skip
            for n in names:
                if n in seen:
                    raise St3mError(f"{n} is given by both {seen[n]} and {where}; give it once")
                seen[n] = where
        base = replace(TrainConfig(), **self.fixed)
        check_config(base)
        for name, vals in [*self.grid.items(), *self.choice.items()]:
            for v in vals:
                check_config(replace(base, **{name: v}))
        for name, (_, lo, hi) in self.ranges.items():
            check_config(replace(base, **{name: lo}))
            check_config(replace(base, **{name: hi}))
        return base


def _once(pairs: list[tuple[str, Any]], where: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for n, v in pairs:
        if n in out:
            raise St3mError(f"{n} is given twice in {where}; give it once")
        out[n] = v
    return out


def make_space(
    sets: list[str] = (),
    grids: list[str] = (),
    choices: list[str] = (),
    uniforms: list[str] = (),
    loguniforms: list[str] = (),
    seeds: int = 0,
) -> SweepSpace:
    """A checked :class:`SweepSpace` from command-line text (``seeds`` > 0: a grid over seed 0..N-1)."""
    if seeds < 0:
        raise St3mError(f"--seeds must be >= 0, got {seeds}")
    fixed = {n: v[0] for n, v in _once([parse_assignment(s, many=False) for s in sets], "--set").items()}
    grid = _once([parse_assignment(g) for g in grids], "--grid")
    if seeds:
        if "seed" in grid:
            raise St3mError("give the seeds once: --seeds N or --grid seed=...")
        grid["seed"] = list(range(seeds))
    ranges = _once(
        [parse_range(u, "uniform") for u in uniforms] + [parse_range(u, "loguniform") for u in loguniforms],
        "--uniform/--loguniform",
    )
    space = SweepSpace(fixed, grid, _once([parse_assignment(c) for c in choices], "--choice"), ranges)
    space.check()
    return space

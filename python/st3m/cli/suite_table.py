"""The tables ``st3m eval --suite`` prints: per trajectory, each controller's metrics and its ratios
to the PID, and a goal verdict (:data:`st3m.eval.suite.GOALS`)."""

from __future__ import annotations

import math
from typing import Any

from st3m.cli.common import console

__all__ = ["print_suite"]


def _f(x: float | None, nd: int) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x:.{nd}f}"


def _r(x: float | None) -> str:
    return "" if x is None else f" ({x:.2f}x)"


def print_suite(out: dict[str, dict[str, Any]], seeds: int, randomize: bool) -> None:
    from rich import box
    from rich.table import Table

    from st3m.eval.suite import meets_goals, ratios

    c = console()
    met: dict[str, int] = {}
    for tname, res in out.items():
        rat = ratios(res)
        tab = Table(title=f"{tname}: {seeds} seed(s), randomisation {'on' if randomize else 'off'}",
                    box=box.SIMPLE_HEAD, collapse_padding=True, pad_edge=False)  # fmt: skip
        for h in ("controller", "mean err m", "max err m", "mean pitch deg", "rate RMS rad/s", "crashed",
                  "goals"):  # fmt: skip
            tab.add_column(h, justify="left" if h == "controller" else "right", overflow="fold")
        for name, r in res.items():
            q = rat[name]
            goal = "-" if name == "pid" or "pid" not in res else ("met" if meets_goals(r, q) else "MISSED")
            if goal != "-":
                met[name] = met.get(name, 0) + (goal == "met")
            tab.add_row(name, _f(r["pos_err_mean_m"], 3) + _r(q["pos_err_mean_m"]),
                        _f(r["pos_err_max_m"], 3) + _r(q["pos_err_max_m"]),
                        _f(r["pitch_mean_abs_deg"], 2) + _r(q["pitch_mean_abs_deg"]),
                        _f(r["rate_rms_rad_s"], 3) + _r(q["rate_rms_rad_s"]),
                        f"{r['n_crashed']}/{r['n_seeds']}", goal)  # fmt: skip
        c.print(tab)
    c.print("goals (ratio to the PID): mean err <= 0.8x, max err <= 1.0x, mean pitch <= 1.0x, "
            "rate RMS <= 1.0x, no crash")  # fmt: skip
    for name, n in met.items():
        c.print(f"{name}: goals met on {n} of {len(out)} trajectories")

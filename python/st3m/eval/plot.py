"""The paper's Fig. 7 for recorded flights: x and altitude against the reference, tracking error, pitch."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from st3m.errors import St3mError
from st3m.flight.log import FlightLog
from st3m.paths import check_output_path

__all__ = ["plot_fig7", "check_output_path", "check_figure_path"]

_COLORS = {"st3m": "tab:blue", "pid": "tab:red"}


def check_figure_path(path: str | Path) -> Path:
    """:func:`check_output_path` for a figure, whose suffix must be a format matplotlib writes."""
    from matplotlib.figure import Figure

    p = Path(path)
    kinds = Figure().canvas.get_supported_filetypes()
    if p.suffix.lower().lstrip(".") not in kinds:
        raise St3mError(
            f"cannot write the plot {p}: its suffix {p.suffix or '(none)'!r} is not a figure format; "
            f"end the name in .png (or {', '.join('.' + k for k in sorted(kinds) if k != 'png')})"
        )
    return check_output_path(p, "plot")


def plot_fig7(logs: list[FlightLog], path: str | Path, vehicle_index: int = 0) -> Path:
    """Write a 4-panel PNG (seed ``vehicle_index`` of each log) to ``path``.

    The folder is created if missing; an unwritable path is a :class:`St3mError`.
    """
    p = check_figure_path(path)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    ref = logs[0]
    ax[0].plot(ref.t, ref.ref[:, 0], "k--", lw=1.2, label="reference")
    ax[1].plot(ref.t, -ref.ref[:, 2], "k--", lw=1.2, label="reference")
    for log in logs:
        i = vehicle_index
        c = _COLORS.get(log.controller)
        lab = {"st3m": "ST3M", "pid": "Dual loop PID"}.get(log.controller, log.controller)
        end = log.crash_step[i] if log.crash_step[i] >= 0 else log.t.size
        t = log.t[:end]
        ax[0].plot(t, log.pos[:end, i, 0], color=c, label=lab)
        ax[1].plot(t, -log.pos[:end, i, 2], color=c, label=lab)
        ax[2].plot(t, np.linalg.norm(log.pos[:end, i] - log.ref[:end], axis=1), color=c, label=lab)
        ax[3].plot(t, np.degrees(log.euler[:end, i, 1]), color=c, label=lab)
    ax[0].set_ylabel("x north (m)")
    ax[1].set_ylabel("altitude -z (m)")
    ax[2].set_ylabel("position error (m)")
    ax[3].set_ylabel("pitch (deg)")
    ax[3].set_xlabel("time (s)")
    for a in ax:
        a.grid(alpha=0.3)
    ax[0].legend(loc="best", fontsize=8)
    fig.suptitle(f"trajectory {ref.trajectory}: translation, tracking error and pitch")
    fig.tight_layout()
    try:
        fig.savefig(p, dpi=120)
    except OSError as exc:
        raise St3mError(f"cannot write the plot {p}: {exc.strerror or exc}; choose another path") from None
    finally:
        plt.close(fig)
    return p

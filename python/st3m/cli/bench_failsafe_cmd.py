"""``st3m bench failsafe``: touchdown speeds of the link-loss failsafe over seeded sim-device runs."""

from __future__ import annotations

import math
from typing import Annotated

import typer

from st3m.cli.common import JsonOpt, VehicleOpt, console, print_json
from st3m.errors import St3mError

__all__ = ["failsafe", "parse_altitudes"]


def parse_altitudes(text: str) -> tuple[float, ...]:
    """``"2,5,10"`` -> (2.0, 5.0, 10.0); each 0.5..100 m."""
    try:
        alts = tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise St3mError(
            f"--altitudes takes heights in m separated by commas (e.g. 2,10,30), got {text!r}"
        ) from None
    if not alts or not all(math.isfinite(a) and 0.5 <= a <= 100.0 for a in alts):
        raise St3mError(f"--altitudes takes heights of 0.5..100 m separated by commas, got {text!r}")
    return alts


def failsafe(
    json: JsonOpt = False,
    vehicle: VehicleOpt = None,
    seeds: Annotated[int, typer.Option("--seeds", help="Runs (seeds 0..N-1 after --first-seed).")] = 20,
    first_seed: Annotated[int, typer.Option("--first-seed", help="Seed of the first run.")] = 0,
    altitudes: Annotated[
        str, typer.Option("--altitudes", help="Link-loss heights, m, cycled over the seeds.")
    ] = "2,5,10,15,20,25,30",
    cruise: Annotated[
        float, typer.Option("--cruise", help="Horizontal speed at link loss, m/s (0 = hover).")
    ] = 0.0,
    randomize: Annotated[
        bool, typer.Option("--randomize/--no-randomize", help="Training randomisation of airframe and wind.")
    ] = True,
    open_loop: Annotated[
        bool,
        typer.Option(
            "--open-loop", help="Vertical-speed loop off: the open-loop throttles of the older firmware."
        ),
    ] = False,
) -> None:
    """Kill the ground station's link in the air over seeded sim-device runs; print the touchdown speeds."""
    from st3m.sim.params import load_vehicle
    from st3m.simdevice.failsafe_bench import bench_failsafe

    alts = parse_altitudes(altitudes)
    veh = load_vehicle(vehicle) if vehicle else load_vehicle()
    c = console()

    def progress(r) -> None:
        if not json:
            c.print(
                f"  seed {r.seed:3d}  {r.altitude_m:5.1f} m  {r.speed_at_loss_m_s:4.1f} m/s  -> touchdown "
                f"{r.touchdown_v_m_s:5.2f} m/s down, {r.touchdown_h_m_s:4.2f} m/s across, "
                f"{'upright' if r.upright else 'NOT upright'}, "
                f"{'disarmed' if r.disarmed else 'NOT disarmed'} {r.disarm_after_touchdown_s:4.2f} s after; "
                f"estimate error {r.est_v_at_loss_m_s:+.2f} m/s at loss, "
                f"{r.est_v_at_touchdown_m_s:+.2f} at touchdown"
            )

    res = bench_failsafe(veh, seeds, alts, cruise, randomize, open_loop, first_seed, progress)
    if json:
        print_json(res)
        return
    mode = "open loop (no vertical-speed loop)" if open_loop else "IMU vertical-speed loop"
    c.print(
        f"st3m bench failsafe: {seeds} seeds, link loss at {', '.join(f'{a:g}' for a in alts)} m, cruise "
        f"{cruise:g} m/s, randomisation {'on' if randomize else 'off'}, {mode}"
    )
    c.print(
        f"touchdown vertical speed: mean {res['touchdown_mean_m_s']:.2f} m/s, worst "
        f"{res['touchdown_worst_m_s']:.2f} m/s (goal <= {res['goal_m_s']:.1f}); "
        f"{res['over_goal']} over the goal, {res['crashes']} crashed, {res['not_disarmed']} not disarmed, "
        f"{seeds - res['touched_down']} never touched down"
    )
    c.print(
        f"vertical-speed estimate error (estimate - truth): worst {res['estimate_error_worst_m_s']:.2f} m/s"
    )

"""Stage II of ST3M: reference trajectories and BalancePath, the hover-target planner."""

from st3m.planning.balancepath import BalanceConfig, BalancePlanner, HoverTargets, balance_path
from st3m.planning.trajectories import Trajectory, builtin, load_trajectory

__all__ = [
    "Trajectory",
    "builtin",
    "load_trajectory",
    "BalanceConfig",
    "HoverTargets",
    "BalancePlanner",
    "balance_path",
]

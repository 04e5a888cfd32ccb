"""st3m: Smooth Transition Trajectory Tracking for a tri-rotor tilt VTOL UAV."""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("st3m")
except PackageNotFoundError:  # running from a source tree without install
    __version__ = "0.0.0+src"

__all__ = ["__version__"]

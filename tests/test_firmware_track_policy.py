"""The track policy the firmware carries is the shipped ONNX one, and the config check knows it.

Read from the shipped files (``python/st3m/data/track_policy.onnx`` and ``track_policy.h``), so a
retrained, re-exported policy passes as well: the header alone (compiled for this host) and the
policy as linked into the firmware core next to the ST3M policy (``libst3m_core_policy.so``,
``st3m_onboard_track_forward``) must give the ONNX commands within the export's parity tolerance.
"""

from __future__ import annotations

import ctypes
import re
import shutil

import numpy as np
import pytest

from st3m.control.onnx_policy import OnnxPolicy
from st3m.envs.observation import OBS2_DIM, OBS2_LAYOUT
from st3m.errors import St3mError
from st3m.export.c_header import c_commands, compile_host_library
from st3m.export.onnx import PARITY_TOL, check_observations
from st3m.firmware.core import ONBOARD_CONTROLLERS, FirmwareCore, default_config
from st3m.firmware.hostlib import load_core
from st3m.paths import POLICY_DIR
from st3m.simdevice.device import DeviceConfig

ONNX = POLICY_DIR / "track_policy.onnx"
HEADER = POLICY_DIR / "track_policy.h"
_fp = ctypes.POINTER(ctypes.c_float)


def _observations() -> np.ndarray:
    obs = check_observations(dim=OBS2_DIM)
    assert obs.shape[1] == OBS2_DIM
    return obs


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
def test_shipped_track_header_equals_shipped_onnx(tmp_path):
    pol = OnnxPolicy(ONNX, expected_layout=OBS2_LAYOUT)
    run = re.search(r'#define ST3M_POLICY_RUN_ID "([^"]*)"', HEADER.read_text())
    assert run is not None and run.group(1) == pol.run_id
    lib = ctypes.CDLL(str(compile_host_library(HEADER, tmp_path / "track.so", cc="gcc")))
    obs = _observations()
    diff = np.abs(c_commands(lib, obs).astype(np.float64) - pol.command(obs)).max(axis=0)
    assert (diff <= PARITY_TOL).all(), diff


def test_firmware_links_the_shipped_track_policy():
    lib = load_core(policy=True)
    lib.st3m_onboard_track_builtin.restype = ctypes.c_bool
    lib.st3m_onboard_track_policy_layout.restype = ctypes.c_char_p
    lib.st3m_onboard_track_forward.argtypes = [_fp, _fp]
    lib.st3m_onboard_track_forward.restype = None
    assert lib.st3m_onboard_track_builtin()
    assert lib.st3m_onboard_track_policy_layout().decode() == OBS2_LAYOUT
    pol = OnnxPolicy(ONNX, expected_layout=OBS2_LAYOUT)
    obs = _observations()
    out = np.full((len(obs), 5), np.nan, np.float32)
    for i in range(len(obs)):
        lib.st3m_onboard_track_forward(obs[i].ctypes.data_as(_fp), out[i].ctypes.data_as(_fp))
    diff = np.abs(out.astype(np.float64) - pol.command(obs)).max(axis=0)
    assert (diff <= PARITY_TOL).all(), diff
    # the core without the policies carries no track policy: its forward answers NaN
    plain = load_core()
    plain.st3m_onboard_track_builtin.restype = ctypes.c_bool
    assert not plain.st3m_onboard_track_builtin()


def test_config_check_takes_track_only_where_it_is_carried():
    cfg = default_config()
    cfg.onboard_controller = ONBOARD_CONTROLLERS["track"]
    core = FirmwareCore(cfg, 0, policy=True)
    assert core.config.onboard_controller == 1
    with pytest.raises(St3mError, match="onboard_controller = 'track'.*does not carry"):
        FirmwareCore(cfg, 0, policy=False)
    cfg.onboard_controller = ONBOARD_CONTROLLERS["pid"] + 1
    with pytest.raises(
        St3mError, match=r"onboard_controller = 3: it is one of 0 \(st3m\), 1 \(track\), 2 \(pid\)"
    ):
        FirmwareCore(cfg, 0, policy=True)


def test_sim_device_option_names():
    assert DeviceConfig(onboard_controller="track").onboard_controller == "track"
    with pytest.raises(St3mError, match="--onboard-controller is one of st3m, track, pid"):
        DeviceConfig(onboard_controller="ppo")

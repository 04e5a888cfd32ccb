"""The simulated device: the firmware core behind a serial port, its world the simulator."""

from st3m.simdevice.device import STATE_NAMES, DeviceConfig, SimDevice
from st3m.simdevice.impair import Channel, Impairments
from st3m.simdevice.sidechannel import SideChannel, encode_sample, parse_udp_url
from st3m.simdevice.transport import LoopbackPort, PtyPort, TcpPort
from st3m.simdevice.world import PHYS_DT_US, SimWorld

__all__ = [
    "DeviceConfig",
    "SimDevice",
    "STATE_NAMES",
    "Impairments",
    "Channel",
    "SideChannel",
    "encode_sample",
    "parse_udp_url",
    "PtyPort",
    "TcpPort",
    "LoopbackPort",
    "SimWorld",
    "PHYS_DT_US",
]

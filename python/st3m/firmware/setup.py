"""The firmware core's setup module (``st3m_setup.h``) and its stored parameters, on the host.

What the Teensy glue does at power-on and on PARAM_SAVE, for a :class:`FirmwareCore`:

* :func:`load_params` decodes a stored parameter image (``st3m_params_load``):
  the config to build the core with and the load status; a blank, corrupt or
  other-version image gives the defaults and a status that says so;
* :class:`CoreSetup` attaches a ``st3m_setup_t`` to the core, with a storage
  callback that writes the image to an :class:`Eeprom` (a file, or memory).

The sim-device uses both, so ``st3m setup`` talks to it as to a vehicle.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass
from pathlib import Path

from st3m.errors import St3mError
from st3m.firmware.core import FirmwareCore, FwConfig
from st3m.firmware.hostlib import load_core

__all__ = ["IMAGE_SIZE", "LOAD_STATUS", "Eeprom", "CoreSetup", "load_params", "param_names"]

IMAGE_SIZE = 84
"""Bytes of the stored parameter image (``ST3M_PARAMS_IMAGE_SIZE``)."""
LOAD_STATUS = ("ok", "blank", "bad-magic", "other-version", "bad-length", "bad-crc", "bad-values")
"""Names of ``st3m_params_status_t`` values, by value (the PARAM_VALUE ``load_status`` field)."""

_STORE_FN = ctypes.CFUNCTYPE(
    ctypes.c_bool, ctypes.POINTER(ctypes.c_uint8), ctypes.c_size_t, ctypes.c_uint32, ctypes.c_void_p
)
_bound: ctypes.CDLL | None = None


def _lib() -> ctypes.CDLL:
    global _bound
    if _bound is None:
        lib = load_core()
        vp = ctypes.c_void_p
        sigs = {
            "st3m_setup_sizeof": ([ctypes.c_int], ctypes.c_size_t),
            "st3m_setup_attach": ([vp, vp, vp, ctypes.c_int, _STORE_FN, vp], None),
            "st3m_setup_param_name": ([ctypes.c_size_t], ctypes.c_char_p),
            "st3m_params_load": (
                [ctypes.c_char_p, ctypes.c_size_t, ctypes.POINTER(FwConfig), vp, ctypes.POINTER(FwConfig)],
                ctypes.c_int,
            ),
            "st3m_setup_test_active": ([vp], ctypes.c_bool),
        }
        for name, (args, res) in sigs.items():
            fn = getattr(lib, name)
            fn.argtypes, fn.restype = args, res
        _bound = lib
    return _bound


def param_names() -> list[str]:
    """The vehicle's parameter names by index (``st3m_setup_param_name``)."""
    lib, out, i = _lib(), [], 0
    while (name := lib.st3m_setup_param_name(i)) is not None:
        out.append(name.decode("ascii"))
        i += 1
    return out


class Eeprom:
    """The parameter image's storage: a file (kept across runs), or memory when ``path`` is None.

    ``fail`` makes writes fail (a worn-out part, for tests).
    """

    def __init__(self, path: str | Path | None = None) -> None:
        self.path = Path(path) if path is not None else None
        self.fail = False
        self.writes: list[tuple[int, bytes]] = []  # (time us, image) of every accepted write
        self._image = b"\xff" * IMAGE_SIZE
        if self.path is not None and self.path.exists():
            data = self.path.read_bytes()
            self._image = data[:IMAGE_SIZE] if data else self._image

    def read(self) -> bytes:
        return self._image

    def write(self, image: bytes, now_us: int) -> bool:
        if self.fail:
            return False
        if self.path is not None:
            try:
                tmp = self.path.with_name(self.path.name + ".tmp")
                tmp.write_bytes(image)
                tmp.replace(self.path)
            except OSError:
                return False
        self._image = bytes(image)
        self.writes.append((now_us, self._image))
        return True


@dataclass(frozen=True)
class LoadedParams:
    """What :func:`load_params` found: the config to run, the parameters, how the image loaded."""

    config: FwConfig
    params: ctypes.Array
    status: int

    @property
    def status_name(self) -> str:
        return LOAD_STATUS[self.status] if 0 <= self.status < len(LOAD_STATUS) else str(self.status)


def load_params(image: bytes, defaults: FwConfig) -> LoadedParams:
    """``st3m_params_load`` of ``image`` over ``defaults`` (what the vehicle does at power-on)."""
    lib = _lib()
    params = (ctypes.c_uint8 * int(lib.st3m_setup_sizeof(1)))()
    cfg = FwConfig()
    base = FwConfig.from_buffer_copy(defaults)
    status = lib.st3m_params_load(bytes(image), len(image), ctypes.byref(base), params, ctypes.byref(cfg))
    return LoadedParams(cfg, params, int(status))


class CoreSetup:
    """A ``st3m_setup_t`` attached to ``core``: setup frames on its USB port are answered.

    Args:
        core: the device, built with ``loaded.config``.
        loaded: the result of :func:`load_params` (None: the core's config, status ok).
        eeprom: where PARAM_SAVE writes (None: the device has no storage).
    """

    def __init__(self, core: FirmwareCore, loaded: LoadedParams | None, eeprom: Eeprom | None) -> None:
        lib = _lib()
        self._lib = lib
        self._mem = (ctypes.c_uint64 * ((int(lib.st3m_setup_sizeof(0)) + 7) // 8))()
        self.eeprom = eeprom
        self._store = _STORE_FN(self._on_store)  # kept alive as long as the device
        self.core = core
        params = None if loaded is None else ctypes.cast(loaded.params, ctypes.c_void_p)
        status = 0 if loaded is None else loaded.status
        store = self._store if eeprom is not None else ctypes.cast(None, _STORE_FN)
        lib.st3m_setup_attach(self._mem, core._dev, params, status, store, None)
        core._keepalive = self  # the C device points at our memory: keep both alive together

    def _on_store(self, image, n, now_us, ctx) -> bool:  # noqa: ARG002 - ctx unused (the C signature)
        if self.eeprom is None or n != IMAGE_SIZE:
            raise St3mError(f"the setup module stored {n} bytes, expected {IMAGE_SIZE}")
        return self.eeprom.write(ctypes.string_at(image, n), int(now_us))

    @property
    def test_active(self) -> bool:
        """Whether a bench output test is running."""
        return bool(self._lib.st3m_setup_test_active(self._mem))

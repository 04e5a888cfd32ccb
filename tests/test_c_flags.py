"""One set of C flags for the firmware core (firmware/flags.mk): the Makefile includes it, the exporter reads
it, platformio.ini's native build repeats it."""

from __future__ import annotations

import configparser
import shlex

import pytest

from st3m.errors import St3mError
from st3m.export.c_header import ARM_FLAGS, HOST_FLAGS
from st3m.firmware.cflags import FLAGS_FILE, core_cflags
from st3m.paths import FIRMWARE_DIR


def test_the_exporter_compiles_with_the_cores_flags():
    flags = core_cflags()
    assert flags[0] == "-std=c99" and "-Werror" in flags and "-Wdouble-promotion" in flags
    assert HOST_FLAGS == flags
    assert ARM_FLAGS[: len(flags)] == flags


def test_the_makefile_takes_its_warnings_from_flags_mk():
    mk = (FIRMWARE_DIR / "Makefile").read_text()
    assert "include flags.mk" in mk and "WARN      := $(ST3M_CFLAGS)" in mk
    assert "-Wall" not in mk  # no second copy of the flags


def test_platformio_native_build_repeats_the_flags():
    ini = configparser.ConfigParser(inline_comment_prefixes=(";",))
    ini.read(FIRMWARE_DIR / "platformio.ini")
    native = tuple(shlex.split(ini["env:native"]["build_flags"]))
    assert native[: len(core_cflags())] == core_cflags()


def test_a_flags_file_without_the_line_is_refused(tmp_path):
    bad = tmp_path / "flags.mk"
    bad.write_text("CFLAGS := -O2\n")
    with pytest.raises(St3mError, match="no 'ST3M_CFLAGS := ...' line"):
        core_cflags(bad)
    with pytest.raises(St3mError, match="cannot read"):
        core_cflags(tmp_path / "none.mk")
    assert FLAGS_FILE.name == "flags.mk"

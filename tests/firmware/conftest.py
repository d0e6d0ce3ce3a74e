"""Fixtures for the firmware tests: the real core built for the host, and frame helpers."""

from __future__ import annotations

import pytest

from mamr_host.firmware_build import build_core_library
from mamr_host.sil.hostcore import HostCore

from core_host import CoreHost


@pytest.fixture(scope="session")
def core_lib(tmp_path_factory):
    """Path of the host shared library of firmware/lib/mamr_core (built once per session)."""
    return build_core_library(tmp_path_factory.mktemp("corelib"))


@pytest.fixture
def core(core_lib):
    """A fresh core, as after power-up with a blank EEPROM."""
    return HostCore(core_lib)


@pytest.fixture
def link(core):
    return CoreHost(core)

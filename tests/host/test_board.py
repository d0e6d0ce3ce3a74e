"""Board client against the SIL firmware on a real pty: handshake, commands, NAKs, no answer,
and a board that resets when the port opens."""

from __future__ import annotations

import os
import threading
import time
import tty

import pytest
from mamr_host import protocol as P
from mamr_host.board_client import BoardClient, BoardError, BoardNak, local_spec_hash
from mamr_host.link import open_link
from mamr_host.virtual_board import VirtualBoard


@pytest.fixture
def board():
    vb = VirtualBoard()
    vb.start_thread()
    link = open_link(f"pty:{vb.path}")
    client = BoardClient(link)
    yield vb, client
    link.close()
    vb.close()


def test_handshake_reports_identity_without_reset(board):
    _vb, client = board
    info = client.handshake()
    assert info.protocol_hash == P.PROTOCOL_HASH and info.mode == "IDLE"
    assert info.param_count == len(P.definition.PARAMS) and not info.reset_seen
    local, _path = local_spec_hash()
    if info.lut_spec_hash != local:
        pytest.skip("the generated LUT header is stale against paper.toml (mamr-codegen build)")
    assert client.check_identity() == []  # the core was built from this checkout's spec


def test_spec_hash_mismatch_is_a_warning_naming_both(board):
    from mamr_codegen.spec import DEFAULT_SPEC
    _vb, client = board
    client.handshake()
    other = DEFAULT_SPEC.with_name("paper_as_printed.toml")  # a different shipped design
    warnings = client.check_identity(str(other))
    assert len(warnings) == 1 and "fuzzy spec hash differs" in warnings[0]
    assert str(other) in warnings[0]


def test_goal_params_and_range_nak(board):
    _vb, client = board
    client.handshake()
    client.goal(1.5, -0.25, 90.0, free_x=True)
    assert client.get_param("goal_x_um")["value"] == 1_500_000
    assert client.get_param("goal_y_um")["value"] == -250_000
    assert client.get_param("goal_beta_bam")["value"] == 16384
    assert client.get_param("free_x")["value"] == 1
    client.set_param("kp_x_mN_per_m", 3210)
    assert client.get_param("kp_x_mN_per_m")["value"] == 3210
    with pytest.raises(BoardNak, match=r"OUT_OF_RANGE \(expected 0\.\.20000 mN/m, found 99999"):
        client.set_param("kp_x_mN_per_m", 99999)
    client.load_defaults()
    default = P.param_by_name("kp_x_mN_per_m").default
    assert client.get_param("kp_x_mN_per_m")["value"] == default != 3210


def test_busy_while_driving_and_stop_always_wins(board):
    vb, client = board
    client.handshake()
    client.start()
    client.send("POSE", t_us=1000, x_um=0, y_um=300_000, yaw_bam=0, valid=1)
    deadline = time.monotonic() + 2
    while vb.engine.outputs().mode != P.enum_value("MODE", "ALIGN") \
            and time.monotonic() < deadline:
        time.sleep(0.01)
    with pytest.raises(BoardNak, match="BUSY.*mamr-host stop"):
        client.set_param("kp_x_mN_per_m", 100)
    client.stop()
    assert client.get_info().mode == "STOPPED"


def test_saved_params_survive_a_virtual_power_cycle(tmp_path):
    eeprom = tmp_path / "eeprom.bin"
    for value, save in ((2500, True), (None, False)):
        vb = VirtualBoard(eeprom_path=eeprom)
        vb.start_thread()
        with open_link(f"pty:{vb.path}") as link:
            client = BoardClient(link)
            client.handshake()
            if save:
                client.set_param("drive_min_mN", value)
                client.save_params()
            else:
                assert client.info.eeprom_status == "OK"
                assert client.get_param("drive_min_mN")["value"] == 2500
        vb.close()


def test_silent_port_is_no_answer():
    master, slave = os.openpty()
    tty.setraw(slave)
    try:
        with open_link(f"pty:{os.ttyname(slave)}") as link, \
                pytest.raises(BoardError, match="no answer from the board.*flashed"):
            BoardClient(link).handshake(wait=0.5)
    finally:
        os.close(master)
        os.close(slave)


def test_board_that_resets_on_open_is_waited_for():
    """A UNO ignores the host while its bootloader runs after the DTR pulse, then answers."""
    vb = VirtualBoard()
    boot_s = 0.8
    thread = threading.Timer(boot_s, vb.start_thread)  # firmware starts after the bootloader
    thread.start()
    try:
        with open_link(f"pty:{vb.path}") as link:
            link.resets_on_open = True  # what a /dev/ttyACM0 link says
            info = BoardClient(link).handshake(wait=3.0)
        assert info.reset_seen and info.answer_after_s >= boot_s - 0.05
    finally:
        thread.join()
        vb.close()

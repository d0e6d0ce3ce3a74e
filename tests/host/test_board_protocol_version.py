"""A board that speaks another protocol is refused by name: the real protocol-4 firmware core
(built from this repository's last protocol-4 commit) against this protocol-5 host."""

from __future__ import annotations

import io
import subprocess
import tarfile
from pathlib import Path

import pytest
from mamr_host import protocol as P
from mamr_host.board_client import BoardClient, BoardError
from mamr_host.firmware_build import build_core_library
from mamr_host.link import open_link
from mamr_host.virtual_board import BoardEngine, VirtualBoard

ROOT = Path(__file__).resolve().parents[2]
#: main before protocol 5 (issue 19's POSE order and TELEMETRY_COMPACT): protocol version 4
LAST_V4_COMMIT = "306f9e0"


def _v4_tree(dest: Path) -> Path:
    """The protocol-4 firmware sources, from git (skip where history is not there: a shallow
    clone or a source tarball)."""
    commit = subprocess.run(["git", "rev-parse", "--verify", "--quiet",
                             f"{LAST_V4_COMMIT}^{{commit}}"], cwd=ROOT, capture_output=True,
                            text=True)
    if commit.returncode != 0:
        pytest.skip(f"the protocol-4 commit {LAST_V4_COMMIT} is not in this clone's history")
    tar = subprocess.run(["git", "archive", commit.stdout.strip(), "firmware", "platformio.ini"],
                         cwd=ROOT, capture_output=True, check=True).stdout
    with tarfile.open(fileobj=io.BytesIO(tar)) as t:
        t.extractall(dest, filter="data")
    return dest


@pytest.fixture(scope="module")
def v4_library(tmp_path_factory):
    root = _v4_tree(tmp_path_factory.mktemp("v4"))
    assert "#define MAMR_PROTOCOL_VERSION 4u" in (
        root / "firmware/include/mamr_protocol.h").read_text()
    return build_core_library(root / "lib", project_dir=root)


def test_a_protocol_4_board_is_refused_naming_both_versions(v4_library):
    vb = VirtualBoard(engine=BoardEngine(library=v4_library))
    vb.start_thread()
    link = open_link(f"pty:{vb.path}")
    try:
        client = BoardClient(link)
        info = client.handshake()
        assert info.protocol_version == 4 and P.PROTOCOL_VERSION == 5
        with pytest.raises(BoardError, match=r"protocol mismatch: board speaks 0x[0-9A-F]{8} "
                                             r"\(version 4\), this host 0x[0-9A-F]{8} "
                                             r"\(version 5\): reflash"):
            client.check_identity()
    finally:
        link.close()
        vb.close()


def test_this_hosts_own_board_passes_the_same_check():
    vb = VirtualBoard()
    vb.start_thread()
    link = open_link(f"pty:{vb.path}")
    try:
        client = BoardClient(link)
        assert client.handshake().protocol_version == P.PROTOCOL_VERSION
        client.check_identity()  # no BoardError (spec warnings aside)
    finally:
        link.close()
        vb.close()

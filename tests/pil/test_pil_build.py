"""Harness build: cached by content, clear errors when the toolchain or simavr is missing."""

from __future__ import annotations

import pytest
from mamr_host.errors import UserError
from mamr_host.pil import build_harness


def test_build_is_cached_by_content(harness, pil_build_dir):
    mtime = harness.stat().st_mtime_ns
    again = build_harness(pil_build_dir)
    assert again == harness and again.stat().st_mtime_ns == mtime


def test_fresh_build_dir_gets_the_same_content_name(harness, tmp_path):
    built = build_harness(tmp_path)
    assert built.parent == tmp_path and built.name == harness.name
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".harness-")]


def test_missing_simavr_headers_name_the_debian_package(tmp_path, harness):
    with pytest.raises(UserError, match="libsimavr-dev"):
        build_harness(tmp_path, include_dir=tmp_path / "no-simavr")


def test_missing_compiler_is_named(tmp_path, harness):
    with pytest.raises(UserError, match="no-such-cc.*gcc"):
        build_harness(tmp_path, cc="no-such-cc")

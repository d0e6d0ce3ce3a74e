"""Property tests (hypothesis) for every host parser that takes bytes from outside: no input
may produce a traceback (only the parser's own one-line error), and none may produce a valid
pose from invalid data. Example counts are kept small: the suite's budget is seconds."""

from __future__ import annotations

import json
import math
import struct

from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from mamr_codegen.errors import UserError
from mamr_host.sources.calibration import Calibration, load_calibration
from mamr_host.runlog import read_run_log
from mamr_host.scenarios import parse_config
from mamr_host.sources import PoseGuard
from mamr_host.sources.replay import load_track
from mamr_host.sources.udp import MAGIC, DatagramError, parse_binary, parse_json

SETTINGS = settings(max_examples=150, deadline=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture])
CAL = Calibration()
numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**400, 10**400),
                    st.text(max_size=5), st.booleans(), st.none())
json_values = st.recursive(numbers, lambda c: st.lists(c, max_size=5) |
                           st.dictionaries(st.text(max_size=5), c, max_size=5), max_leaves=12)
datagrams = st.dictionaries(st.sampled_from(["t", "x", "y", "theta", "p", "q", "valid",
                                             "frame", "body"]), json_values, max_size=9)


def _finite(*vs) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
               and abs(v) < 1e300 for v in vs)


@SETTINGS
@given(datagrams)
def test_udp_json_never_raises_and_never_validates_bad_data(d):
    data = json.dumps(d, allow_nan=True).encode()
    try:
        pose, _body = parse_json(data, CAL, 1.0)
    except DatagramError:
        return
    pose = PoseGuard().check(pose)
    if pose.valid:
        assert d.get("valid", True) is True
        assert math.isfinite(pose.t) and all(math.isfinite(v) for v in (pose.x, pose.y, pose.yaw))
        if "x" in d and "p" not in d and "q" not in d:
            assert _finite(d["x"], d["y"], d["theta"])


@SETTINGS
@given(st.binary(max_size=100))
def test_udp_bytes_never_raise(data):
    for parse in (lambda b: parse_json(b, CAL, 0.0), lambda b: parse_binary(b, CAL)):
        try:
            parse(data)
        except DatagramError:
            pass


@SETTINGS
@given(st.sampled_from([1, 2]), st.integers(0, 255), st.integers(0, 2**32 - 1),
       st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=8, max_size=8))
def test_udp_binary_never_validates_non_finite_values(layout, flags, frame, vals):
    body = struct.pack("<3d", *vals[1:4]) if layout == 1 else struct.pack("<3d4d", *vals[1:8])
    data = struct.pack("<4sBBHId", MAGIC, layout, flags, 0, frame, vals[0]) + body
    try:
        pose = parse_binary(data, CAL)
    except DatagramError:
        return
    pose = PoseGuard().check(pose)
    if pose.valid:
        assert flags & 1 and math.isfinite(vals[0])
        assert all(math.isfinite(v) for v in (pose.x, pose.y, pose.yaw))


cells = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr), st.just(""),
                  st.text(alphabet="0123456789.-eE,x\"\n", max_size=6))


@SETTINGS
@given(st.lists(st.lists(cells, min_size=0, max_size=6), max_size=8),
       st.sampled_from(["t,x,y,theta", "t,x,y,theta,valid",
                        "t,x,y,theta,mode,brake1,brake2,drive,F", "t,x"]))
def test_replay_csv_and_run_logs_only_fail_with_one_line(tmp_path_factory, rows, header):
    f = tmp_path_factory.mktemp("p") / "r.csv"
    f.write_text(header + "\n" + "\n".join(",".join(r) for r in rows) + "\n")
    for load in (load_track, read_run_log):
        try:
            load(f)
        except UserError as exc:
            assert "\n" not in str(exc)


@SETTINGS
@given(json_values)
def test_calibration_files_only_fail_with_one_line(tmp_path_factory, value):
    f = tmp_path_factory.mktemp("c") / "cal.json"
    f.write_text(json.dumps(value, allow_nan=True))
    try:
        load_calibration(f)
    except UserError as exc:
        assert "\n" not in str(exc)


@SETTINGS
@given(st.text(max_size=40))
def test_cli_triples_are_finite_bounded_or_refused(text):
    try:
        x, y, th = parse_config(text, "--goal")
    except UserError:
        return
    assert all(math.isfinite(v) for v in (x, y, th)) and abs(x) <= 100 and abs(y) <= 100
    assert abs(th) <= 360


SPEC_KEYS = st.sampled_from(["samples", "points", "threshold", "hysteresis", "lo", "hi",
                             "params", "name", "method"])


@SETTINGS
@given(st.binary(max_size=300))
def test_spec_toml_and_fis_bytes_only_fail_with_one_line(tmp_path_factory, data):
    from mamr_codegen.fis import read_fis
    from mamr_codegen.spec import load_spec
    d = tmp_path_factory.mktemp("s")
    (d / "s.toml").write_bytes(data)
    (d / "s.fis").write_bytes(data)
    for load in (lambda: load_spec(d / "s.toml"), lambda: read_fis(d / "s.fis")):
        try:
            load()
        except UserError as exc:
            assert "\n" not in str(exc).strip()


@SETTINGS
@example("samples", 100_000_000_000)
@example("samples", math.nan)
@given(SPEC_KEYS, st.one_of(st.integers(-10**12, 10**12), st.floats(allow_nan=True),
                            st.text(max_size=4)))
def test_a_mutated_paper_spec_only_fails_with_one_line(tmp_path_factory, key, value):
    """One value of the shipped spec replaced by anything: loads, or one clear line."""
    import re

    from mamr_codegen.paths import DEFAULT_SPEC
    from mamr_codegen.spec import load_spec
    text = DEFAULT_SPEC.read_text()
    lit = json.dumps(value) if not isinstance(value, float) else (
        "nan" if math.isnan(value) else ("inf" if value == math.inf else
                                         "-inf" if value == -math.inf else repr(value)))
    mutated = re.sub(rf"(?m)^(\s*{key}\s*=\s*).*$", lambda m: m.group(1) + lit, text, count=1)
    f = tmp_path_factory.mktemp("m") / "m.toml"
    f.write_text(mutated)
    try:
        spec = load_spec(f)
    except UserError as exc:
        assert "\n" not in str(exc).strip()
        return
    assert spec.defuzz.samples <= 10**6  # a spec that loads can be built

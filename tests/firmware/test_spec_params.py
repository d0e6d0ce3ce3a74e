"""A spec's [params]: compiled into the header's parameter defaults, reported over the wire,
still changed by SET_PARAM, and the same numbers on the host side (wire.default_params)."""

from __future__ import annotations

from pathlib import Path

import pytest

from mamr_codegen import protocol as P
from mamr_codegen.spec import DEFAULT_SPEC
from mamr_host.sil.hostcore import HostCore
from mamr_host.sil.spec_library import sil_library_for_spec
from mamr_host.wire import default_params

from core_host import CoreHost

#: Off the protocol's defaults on purpose, inside their ranges.
SET = {"align_drive_mN": 4711, "est_beta_q16": 333, "speed_gain_mN_per_mm": 7,
       "steer_max_bam": 5000}


@pytest.fixture(scope="module")
def spec_with_params(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("spec_params") / "with_params.toml"
    lines = "\n".join(f"{k} = {v}" for k, v in SET.items())
    path.write_text(DEFAULT_SPEC.read_text(encoding="utf-8") + f"\n[params]\n{lines}\n",
                    encoding="utf-8")
    return path


def _get(link: CoreHost, name: str) -> dict:
    (reply,) = link.send("GET_PARAM", param_id=P.PARAMS[[p.name for p in P.PARAMS].index(name)].id)
    return reply.fields


def test_header_defaults_are_the_specs_and_set_param_still_works(spec_with_params):
    link = CoreHost(HostCore(sil_library_for_spec(spec_with_params)))
    host_side = default_params(spec_with_params)
    plain = default_params(DEFAULT_SPEC)
    for p in P.PARAMS:
        got = _get(link, p.name)
        want = SET.get(p.name, plain[p.name])
        assert got["default_value"] == got["value"] == want == host_side[p.name], p.name
    assert link.set_param("align_drive_mN", 5200).name == "ACK"
    assert _get(link, "align_drive_mN")["value"] == 5200
    assert _get(link, "align_drive_mN")["default_value"] == 4711

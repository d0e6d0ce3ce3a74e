"""Adding a control law is a new file plus one registration line (docs/controller.md, "Adding
a third law"): a copy of the tree gets a tiny law, mamr_law_bang.c, and one line in the LAW enum
of its protocol definition; nothing else is edited. The protocol generator, the SIL core build,
the Engine seam (``make_engine("sil", law="bang")``), the ``--law`` choices and, with the AVR
toolchain, the UNO image in simavr (``build_firmware(law=...)``, no platformio environment of
its own) then run it, and what runs is that file's law, decision by decision.

The copy is driven in a child interpreter that imports the copy's ``mamr_codegen`` and
``mamr_host``, so the one edited line is the only registration the host sees.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from mamr_host.firmware_build import ROOT, law_env

#: The whole law: brakes on the sign of the heading error alone, with Algorithm 1's hysteresis.
BANG_C = r"""/* A test law: brake on the heading error alone (tests/sil/test_third_law.py). */
#include "mamr_law.h"

#if MAMR_LAW == MAMR_LAW_BANG

#include "mamr_ctrl.h"

enum { SIDE, DIR };

#define BANG_ON_BAM 364  /* 2 deg */
#define BANG_OFF_BAM 182 /* 1 deg */

void mamr_law_reset(mamr_law_t *s)
{
    s->r[SIDE] = 0;
    s->r[DIR] = 1;
}

void mamr_law_step(mamr_law_t *s, const mamr_params_t *p, const mamr_law_in_t *in,
                   mamr_law_out_t *out)
{
    int16_t e_th, de_th;
    (void)p;
    if (mamr_law_mirror(s, DIR, in, &e_th, &de_th)) {
        s->r[SIDE] = 0;
    }
    out->u_raw = e_th;
    s->r[SIDE] = mamr_ctrl_algorithm1((int8_t)s->r[SIDE], e_th, BANG_ON_BAM, BANG_OFF_BAM);
    out->brake = (int8_t)s->r[SIDE];
    out->drive_mN = in->drive_mN;
}

#endif
"""
BANG_ON, BANG_OFF = 364, 182
DRIVING = (3, 4)  # MODE ALIGN, APPROACH_X
#: The registration line, inserted after the SMC's entry of the LAW enum.
REGISTRATION = '        ("BANG", 2, "test law: brakes on the sign of e_theta (mamr_law_bang.c)"),\n'
SMC_ENTRY_END = '"sat(k e_y) (mamr_law_smc.c)"),\n'

CHILD = r"""
import contextlib, io, json, sys
from pathlib import Path
from mamr_host import firmware_build
from mamr_host.cli import main
from mamr_host.scenarios import get_scenario
from mamr_host.sil import closed_loop
from mamr_host.sil.engine import make_engine

out = Path(sys.argv[1])
pil = sys.argv[2] == "1"
result = {"root": str(firmware_build.ROOT), "laws": firmware_build.law_names()}
buf = io.StringIO()
with contextlib.redirect_stdout(buf):
    result["sim_rc"] = main(["sim", "--law", "bang", "--scenario", "free_x", "--json"])
result["sim"] = json.loads(buf.getvalue().strip().splitlines()[-1])
engines = {"sil": make_engine("sil", law="bang")}
if pil:
    engines["pil"] = make_engine("pil", law="bang")
for name, eng in engines.items():
    closed_loop.run(get_scenario("hf_y0.5_th30"), eng, duration=12.0)
    if name == "sil":
        (info,) = [f for f in eng._send("INFO_REQ", 13.0) if f.name == "INFO"]
        result["law_id"] = info.fields["law_id"]
    result[name] = [{"brake1": f["outputs"] & 1, "brake2": f["outputs"] >> 1 & 1,
                     **{k: f[k] for k in ("mode", "law_out_raw", "e_theta_bam", "drive_mN")}}
                    for f in eng.telemetry_frames]
print(json.dumps(result))
"""


def _tree(tmp: Path) -> Path:
    """A checkout of the firmware, the protocol definition, the host and platformio.ini (the
    host finds its checkout from where it lives, so the copy builds the copy's sources)."""
    tree = tmp / "tree"
    for rel in ("firmware/lib", "firmware/include", "firmware/src", "codegen/mamr_codegen",
                "host/mamr_host"):
        shutil.copytree(ROOT / rel, tree / rel, ignore=shutil.ignore_patterns("__pycache__"))
    (tree / "docs").mkdir()
    shutil.copy(ROOT / "docs/protocol.md", tree / "docs/protocol.md")
    shutil.copy(ROOT / "platformio.ini", tree / "platformio.ini")
    return tree


def _register(tree: Path) -> None:
    """The new file and the one line; nothing else."""
    (tree / "firmware/lib/mamr_core/mamr_law_bang.c").write_text(BANG_C)
    definition = tree / "codegen/mamr_codegen/protocol.py"
    text = definition.read_text()
    assert text.count(SMC_ENTRY_END) == 1
    definition.write_text(text.replace(SMC_ENTRY_END, SMC_ENTRY_END + REGISTRATION))


def _pil_tools() -> bool:
    from mamr_host.pil.build import SIMAVR_INCLUDE

    return bool(shutil.which("avr-gcc") and shutil.which("gcc")
                and (SIMAVR_INCLUDE / "sim_avr.h").is_file())


@pytest.fixture(scope="module")
def third_law(tmp_path_factory) -> dict:
    tmp = tmp_path_factory.mktemp("third_law")
    tree = _tree(tmp)
    _register(tree)
    env = {**os.environ, "PYTHONPATH": f"{tree / 'codegen'}:{tree / 'host'}",
           "MAMR_BUILD_DIR": str(tmp / "build")}
    gen = subprocess.run([sys.executable, "-m", "mamr_codegen.protocol", "--root", str(tree)],
                         env=env, capture_output=True, text=True, check=True)
    assert "mamr_protocol.h" in gen.stdout
    run = subprocess.run([sys.executable, "-c", CHILD, str(tmp / "build"),
                          "1" if _pil_tools() else "0"], cwd=tree,
                         env=env, capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stderr[-3000:]
    return {"tree": tree, **json.loads(run.stdout.strip().splitlines()[-1])}


def test_the_registration_is_one_line(third_law):
    diff = subprocess.run(["diff", str(ROOT / "codegen/mamr_codegen/protocol.py"),
                           str(third_law["tree"] / "codegen/mamr_codegen/protocol.py")],
                          capture_output=True, text=True).stdout
    added = [ln for ln in diff.splitlines() if ln.startswith(">")]
    removed = [ln for ln in diff.splitlines() if ln.startswith("<")]
    assert added == ["> " + REGISTRATION.rstrip("\n")] and removed == []


def test_the_host_offers_the_new_law(third_law):
    assert Path(third_law["root"]) == third_law["tree"]
    assert third_law["laws"][-1] == "bang"
    assert third_law["law_id"] == 2  # INFO reports it
    # `mamr-host sim --law bang` (its --law choices are the LAW enum) runs it end to end; a
    # law that steers on the heading alone does not bring y in, so the run does not park
    sim = third_law["sim"]
    assert sim["law"] == "bang" and sim["final_mode"] in ("ALIGN", "APPROACH_X", "HALTED")
    assert third_law["sim_rc"] == (0 if sim["converged"] else 1)


def _assert_bang_ran(frames: list[dict]) -> None:
    """Every driving step's output is the heading error and its brakes Algorithm 1 of it."""
    driving = [f for f in frames if f["mode"] in DRIVING]
    assert len(driving) > 500
    side = 0
    for f in frames:
        if f["mode"] not in DRIVING:
            side = 0
            continue
        # forward drive throughout this run: the mirror leaves e_theta as it is
        assert f["drive_mN"] >= 0 and f["law_out_raw"] == f["e_theta_bam"]
        u = f["law_out_raw"]
        if u >= BANG_ON:
            side = 1
        elif u <= -BANG_ON:
            side = -1
        elif not ((side > 0 and u > BANG_OFF) or (side < 0 and u < -BANG_OFF)):
            side = 0
        assert (f["brake1"], f["brake2"]) == (int(side > 0), int(side < 0))
    assert any(f["brake1"] or f["brake2"] for f in driving)  # it did steer


def test_sil_runs_the_new_file(third_law):
    _assert_bang_ran(third_law["sil"])


def test_pil_runs_the_new_file_without_an_environment(third_law):
    if "pil" not in third_law:
        pytest.skip("PIL needs avr-gcc and simavr (Debian gcc-avr, libsimavr-dev)")
    _assert_bang_ran(third_law["pil"])
    # the same decisions as the host build, step for step (bit-identical cores)
    n = min(len(third_law["pil"]), len(third_law["sil"]))
    assert n > 1000 and third_law["pil"][:n] == third_law["sil"][:n]


def test_law_env_falls_back_to_the_default_image(third_law):
    assert law_env("fuzzy") == ("uno", None)
    assert law_env("smc") == ("uno_smc", None)
    assert law_env("bang", third_law["tree"]) == ("uno", "bang")

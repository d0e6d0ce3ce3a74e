"""firmware/scripts/pio_codegen.py (PlatformIO's pre-build step) regenerates the headers of the
project PlatformIO builds ($PROJECT_DIR), not of whatever checkout mamr was installed from."""

from __future__ import annotations

import json
import os
import shutil
import stat
import sys

from mamr_host.firmware_build import ROOT

SCRIPT = ROOT / "firmware" / "scripts" / "pio_codegen.py"


class FakeEnv:
    """The two SCons calls the script makes."""

    def __init__(self, project):
        self.project = str(project)
        self.exit_code = None

    def subst(self, text):
        assert text == "$PROJECT_DIR"
        return self.project

    def Exit(self, code):  # noqa: N802 (SCons' name)
        self.exit_code = code


def test_headers_are_written_into_the_project_being_built(tmp_path, monkeypatch):
    project = tmp_path / "project"
    shutil.copytree(ROOT / "codegen", project / "codegen")
    shutil.copytree(ROOT / "firmware" / "include", project / "firmware" / "include")
    (project / "docs").mkdir()
    shutil.copy(ROOT / "docs" / "protocol.md", project / "docs" / "protocol.md")
    header = project / "firmware" / "include" / "mamr_protocol.h"
    header.write_text("stale\n")
    # a mamr-codegen on PATH that records how it was called
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    record = tmp_path / "call.json"
    fake = bin_dir / "mamr-codegen"
    fake.write_text(f"#!{sys.executable}\nimport json, os, sys\n"
                    f"json.dump({{'argv': sys.argv[1:], 'cwd': os.getcwd(), "
                    f"'pythonpath': os.environ.get('PYTHONPATH')}}, open({str(record)!r}, 'w'))\n")
    fake.chmod(fake.stat().st_mode | stat.S_IEXEC)
    monkeypatch.setenv("PATH", f"{bin_dir}{os.pathsep}{os.environ['PATH']}")
    env = FakeEnv(project)
    exec(compile(SCRIPT.read_text(), str(SCRIPT), "exec"),  # noqa: S102 (what SCons does)
         {"Import": lambda _name: None, "env": env, "__name__": "pio_codegen"})
    assert env.exit_code is None
    assert header.read_text() != "stale\n"
    assert header.read_text() == (ROOT / "firmware/include/mamr_protocol.h").read_text()
    call = json.loads(record.read_text())
    assert call["argv"] == ["build", str(project / "codegen/mamr_codegen/specs/paper.toml"),
                            "-o", str(project / "firmware/include/mamr_lut_table.h")]
    assert call["cwd"] == str(project) and call["pythonpath"] == str(project / "codegen")

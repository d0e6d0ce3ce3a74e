"""docs/safety.md: its tables are rendered from docs/safety-figures.json, which
scripts/safety_figures.py measures; the page and the JSON must agree, and every test the page
names must exist."""

from __future__ import annotations

import importlib.util
import json
import re

from mamr_host.firmware_build import ROOT

DOC = ROOT / "docs" / "safety.md"


def _script():
    spec = importlib.util.spec_from_file_location("safety_figures",
                                                  ROOT / "scripts" / "safety_figures.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_tables_match_the_measured_figures():
    s = _script()
    fig = json.loads(s.FIGURES.read_text())
    doc = DOC.read_text()
    assert s.splice(doc, s.render(fig)) == doc, "run: python3 scripts/safety_figures.py"


def test_every_test_the_page_names_exists():
    names = set(re.findall(r"`(?:\w+\.py::)?(test_\w+)\b(?!\.py)", DOC.read_text()))
    assert len(names) > 15
    sources = "".join(p.read_text() for p in (ROOT / "tests" / "reliability").glob("test_*.py"))
    missing = sorted(n for n in names if f"def {n}" not in sources)
    assert not missing, missing


def test_every_known_bug_on_the_page_is_a_strict_xfail():
    doc = DOC.read_text().split("## Known bugs found by these tests (open)")[1].split("\n## ")[0]
    sources = "".join(p.read_text() for p in (ROOT / "tests" / "reliability").glob("test_*.py"))
    names = re.findall(r"`(?:\w+\.py::)?(test_\w+)\b(?!\.py)", doc)
    # Either the page lists open bugs, each a strict xfail, or it says there are none and no
    # reliability test is a strict xfail any more.
    strict = len(re.findall(r"xfail\(\s*strict=True", sources))
    assert names or (doc.strip().startswith("None.") and strict == 0), doc
    assert strict >= len(names)
    for name in names:
        body = sources.split(f"def {name}")[0].rsplit("\n\n\n", 1)[-1]
        assert "xfail" in body, f"{name} is listed as a known bug but not marked xfail"

"""docs/robustness.md: its generated tables are current, and the shipped sets it names exist."""

from mamr_host.robustness import doctables
from mamr_host.robustness.uncertainty import SETS_DIR


def test_generated_tables_are_current():
    text = doctables.DOC.read_text(encoding="utf-8")
    assert doctables.render(text) == text, (
        "docs/robustness.md is stale: run python3 -m mamr_host.robustness.doctables")
    for block in ("keys", "classes", "knobs"):
        assert f"<!-- generated: {block} " in text


def test_every_shipped_set_is_documented():
    text = doctables.DOC.read_text(encoding="utf-8")
    for f in SETS_DIR.glob("*.toml"):
        assert f"`{f.name}`" in text, f.name

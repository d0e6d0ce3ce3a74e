"""splice_generated: the one rule by which generators rewrite their blocks inside a doc."""

from __future__ import annotations

import pytest
from mamr_codegen.docblocks import splice_generated

DOC = ("# Title\nprose\n<!-- gen: a (by x) -->\nold a\n<!-- end -->\nmiddle\n"
       "<!-- gen: b (by x) -->\nold b\n<!-- end -->\ntail\n")


def test_only_the_block_is_rewritten_and_both_markers_kept():
    out = splice_generated(DOC, "<!-- gen: a ", "<!-- end -->", "new a\n")
    assert out == DOC.replace("old a\n", "new a\n")
    assert splice_generated(out, "<!-- gen: a ", "<!-- end -->", "new a\n") == out


def test_every_block_with_the_marker_is_rewritten():
    out = splice_generated(DOC, "<!-- gen: ", "<!-- end -->", "x\n")
    assert out.count("x\n") == 2 and "old" not in out and out.endswith("middle\n".join(
        ["<!-- end -->\n", "<!-- gen: b (by x) -->\nx\n<!-- end -->\ntail\n"]))


def test_a_missing_marker_is_named():
    with pytest.raises(ValueError, match=r"docs/x.md: marker '<!-- gen: c ' not found"):
        splice_generated(DOC, "<!-- gen: c ", "<!-- end -->", "", "docs/x.md")
    with pytest.raises(ValueError, match="has no '<!-- stop -->' after it"):
        splice_generated(DOC, "<!-- gen: a ", "<!-- stop -->", "", "docs/x.md")

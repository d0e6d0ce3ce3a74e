"""``--spec FILE.toml`` as the simulators take it: one check, one help text.

The check is the validation layer's readable-file check plus the spec parser itself, so a bad
key is refused before any work starts, by file and key, in one line; the option's value is a
:class:`mamr_host.sil.spec_library.SpecDesign` (text, label, path) ready for every engine.
"""

from __future__ import annotations

from pathlib import Path

from mamr_codegen.validate import InputFile

from .errors import UserError

MAX_SPEC_BYTES = 1 << 20


class SpecFile(InputFile):
    """A controller spec TOML that parses (``mamr-codegen check`` would accept it)."""

    kind = "spec file"

    def __init__(self) -> None:
        super().__init__(text=True, suffixes=(".toml",), max_bytes=MAX_SPEC_BYTES)

    def convert(self, text: str):
        from .sil.spec_library import load_design

        self.check(text)
        try:
            return load_design(Path(text))
        except UserError as exc:
            self.fail(f"a valid controller spec ({exc})", text)

    def bad_values(self, scratch: Path) -> list[str]:
        bad = scratch / "bad-spec.toml"
        bad.write_text("[meta]\nname = 'broken'\n[lut]\npoints = 'many'\n", encoding="utf-8")
        not_toml = scratch / "spec.txt"
        not_toml.write_text("[meta]\n", encoding="utf-8")
        return [*super().bad_values(scratch), str(bad), str(not_toml)]


def spec_file() -> SpecFile:
    return SpecFile()


def add_spec_option(parser, effect: str) -> None:
    """``--spec FILE.toml`` on a simulator command; ``effect`` says what it changes there."""
    parser.add_argument("--spec", type=spec_file(), default=None, metavar="FILE.toml",
                        help=f"controller spec to run instead of the committed table: {effect}; "
                        "firmware/include/mamr_lut_table.h is never touched")

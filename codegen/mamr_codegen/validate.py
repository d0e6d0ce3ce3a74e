"""One validation layer for command-line values: numbers, files, names (argparse ``type=``).

Every option of ``mamr-codegen`` and ``mamr-host`` that takes a value declares one of these as its
``type=`` (or ``choices=``), so a bad value is refused while the arguments are parsed, before any
run starts, as one line naming the option, what was expected (with the unit) and what was found::

    p.add_argument("--duration", type=validate.number(lo=0, hi=3600, lo_open=True, unit="s"))
    p.add_argument("--seed", type=validate.integer(lo=0))
    p.add_argument("--out", type=validate.output_file(suffixes=(".json",)))
    p.add_argument("spec", type=validate.input_file(text=True))

Each check also knows values it must refuse (:meth:`Check.bad_values`, derived from its own
bounds and kind): the bad-input matrix test (``tests/host/test_cli_matrix.py``) walks the argparse
definitions of both CLIs and feeds them to every option, so a new option is covered the moment it
is added, and an option without a check fails that test by name.

Writers use :func:`write_text` / :func:`write_bytes`: a full disk or a vanished directory is a
one-line error naming the file, and the file written is the file the user named.
"""

from __future__ import annotations

import argparse
import math
import os
import stat
import sys
from pathlib import Path
from typing import Callable, Iterable

from .errors import UserError

#: How an unwritable or missing path shows up in the bad-input matrix (created under a scratch dir).
_MISSING_DIR = "no-such-dir/x"


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line (``prog: error: ...``) and exit 2.

    argparse prints the whole usage block before the error; with a dozen options that buries the
    culprit. Sub-parsers made with ``add_subparsers().add_parser`` inherit this class.
    """

    def error(self, message: str):  # noqa: D102 - argparse's hook
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


class Check:
    """An argparse ``type=``: converts one command-line string or raises ArgumentTypeError.

    Subclasses set :attr:`kind` and implement :meth:`convert` and :meth:`bad_values`. The
    instance's ``__name__`` is what argparse would print for a plain ValueError.
    """

    kind = "value"

    def __init__(self) -> None:
        self.__name__ = self.kind

    def __call__(self, text: str):
        try:
            return self.convert(text)
        except UserError as exc:  # reuse the parsers' own one-line messages
            raise argparse.ArgumentTypeError(str(exc)) from None

    def convert(self, text: str):
        raise NotImplementedError

    def bad_values(self, scratch: Path) -> list[str]:
        """Strings this check must refuse; ``scratch`` is an empty directory to make files in."""
        raise NotImplementedError

    def example(self) -> str | None:
        """A string this check accepts (to fill the positionals before a tested one), if any."""
        return None

    def fail(self, expected: str, text: str):
        raise argparse.ArgumentTypeError(f"expected {expected}, found {text!r}")


class PathCheck(Check):
    """A check of a path: ``as_path`` gives a Path, else the text as typed."""

    def __init__(self, as_path: bool = False) -> None:
        super().__init__()
        self.as_path = as_path

    #: Endings a file name must have (lower case; empty: any).
    suffixes: tuple[str, ...] = ()

    def value(self, text: str):
        """What the checked ``text`` converts to."""
        return Path(text) if self.as_path else text

    def describe(self) -> str:
        return self.kind

    def named(self, text: str) -> Path:
        """``text`` as a Path when it can name a file with one of :attr:`suffixes`."""
        if not text or "\0" in text:
            self.fail(self.describe(), text)
        path = Path(text)
        if self.suffixes and path.suffix.lower() not in self.suffixes:
            self.fail(self.describe(), text)
        return path


def _fmt(v: float) -> str:
    return f"{v:g}"


class Number(Check):
    """A finite float, optionally bounded (open or closed ends), with its unit in the messages."""

    kind = "number"

    def __init__(self, lo: float | None = None, hi: float | None = None, unit: str = "",
                 lo_open: bool = False, hi_open: bool = False) -> None:
        super().__init__()
        self.lo, self.hi, self.unit = lo, hi, unit
        self.lo_open, self.hi_open = lo_open, hi_open

    def describe(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        if self.lo is None and self.hi is None:
            return f"a finite number{unit}"
        left = "(" if self.lo_open or self.lo is None else "["
        right = ")" if self.hi_open or self.hi is None else "]"
        lo = "-inf" if self.lo is None else _fmt(self.lo)
        hi = "inf" if self.hi is None else _fmt(self.hi)
        return f"a number in {left}{lo}, {hi}{right}{unit}"

    def convert(self, text: str) -> float:
        try:
            v = float(text)
        except (TypeError, ValueError):
            self.fail(self.describe(), text)
        if not math.isfinite(v):
            self.fail(self.describe(), text)
        if self.lo is not None and (v < self.lo or (self.lo_open and v == self.lo)):
            self.fail(self.describe(), text)
        if self.hi is not None and (v > self.hi or (self.hi_open and v == self.hi)):
            self.fail(self.describe(), text)
        return v

    def bad_values(self, scratch: Path) -> list[str]:
        out = ["nan", "inf", "-inf", "1e309", "x", ""]
        if self.lo is not None:
            out.append(_fmt(self.lo) if self.lo_open else repr(self.lo - max(1.0, abs(self.lo))))
        if self.hi is not None:
            out.append(_fmt(self.hi) if self.hi_open else repr(self.hi + max(1.0, abs(self.hi))))
        return out

    def example(self) -> str:
        if self.lo is not None and self.hi is not None:
            return repr((self.lo + self.hi) / 2)
        if self.lo is not None:
            return repr(self.lo + 1.0)
        return repr(0.0 if self.hi is None else self.hi - 1.0)


class Integer(Check):
    """A base-10 integer, optionally bounded (closed ends), with its unit in the messages."""

    kind = "integer"

    def __init__(self, lo: int | None = None, hi: int | None = None, unit: str = "") -> None:
        super().__init__()
        self.lo, self.hi, self.unit = lo, hi, unit

    def describe(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        if self.lo is not None and self.hi is not None:
            return f"an integer in {self.lo}..{self.hi}{unit}"
        if self.lo is not None:
            return f"an integer >= {self.lo}{unit}"
        if self.hi is not None:
            return f"an integer <= {self.hi}{unit}"
        return f"an integer{unit}"

    def convert(self, text: str) -> int:
        try:
            v = int(text.strip().replace("_", ""), 10)
        except (AttributeError, ValueError):
            self.fail(self.describe(), text)
        if (self.lo is not None and v < self.lo) or (self.hi is not None and v > self.hi):
            self.fail(self.describe(), text)
        return v

    def bad_values(self, scratch: Path) -> list[str]:
        out = ["1.5", "x", "", "nan"]
        if self.lo is not None:
            out.append(str(self.lo - 1))
        if self.hi is not None:
            out.append(str(self.hi + 1))
        return out

    def example(self) -> str:
        return str(self.lo if self.lo is not None else (self.hi if self.hi is not None else 0))


def _nearest_existing(path: Path) -> Path:
    p = path.absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _writable_dir(d: Path) -> bool:
    return d.is_dir() and os.access(d, os.W_OK | os.X_OK)


class OutputFile(PathCheck):
    """A file to write: a regular file or a new name in a writable directory (made if missing
    when ``make_parents``), with one of ``suffixes``; ``-`` is stdout when ``allow_stdout``.

    Devices (``/dev/full``), directories and FIFOs are refused: a run must not start when its
    result cannot be kept. The path is returned unchanged, so what is printed is what is written.
    """

    kind = "output file"

    def __init__(self, suffixes: Iterable[str] = (), allow_stdout: bool = False,
                 make_parents: bool = False, as_path: bool = False,
                 allow_empty: bool = False) -> None:
        super().__init__(as_path)
        self.suffixes = tuple(s.lower() for s in suffixes)
        self.allow_stdout, self.make_parents = allow_stdout, make_parents
        self.allow_empty = allow_empty

    def describe(self) -> str:
        what = "a writable file"
        if self.suffixes:
            what += " ending in " + "/".join(self.suffixes)
        return what + (" (or - for stdout)" if self.allow_stdout else "")

    def convert(self, text: str):
        if (self.allow_stdout and text == "-") or (self.allow_empty and text == ""):
            return text
        self.check(text)
        return self.value(text)

    def check(self, text: str) -> None:
        path = self.named(text)
        if path.exists() or path.is_symlink():
            try:
                mode = path.stat().st_mode
            except OSError as exc:
                raise argparse.ArgumentTypeError(f"{text}: {exc.strerror}") from None
            if stat.S_ISDIR(mode):
                self.fail(self.describe() + ", not a directory", text)
            if not stat.S_ISREG(mode):
                self.fail(self.describe() + ", not a device or pipe", text)
            if not os.access(path, os.W_OK):
                self.fail(self.describe() + " (permission denied)", text)
            return
        parent = path.absolute().parent
        if not parent.exists() and self.make_parents:
            parent = _nearest_existing(parent)
        if not _writable_dir(parent):
            reason = "no such directory" if not parent.exists() else "a directory I can write"
            self.fail(f"{self.describe()} in {reason}: {parent}", text)

    def bad_values(self, scratch: Path) -> list[str]:
        d = scratch / "a-directory"
        d.mkdir(exist_ok=True)
        out = [str(d), "/dev/full"] + ([] if self.allow_empty else [""])
        if not self.make_parents:
            out.append(str(scratch / _MISSING_DIR))
        else:
            f = scratch / "a-file"
            f.write_text("x")
            out.append(str(f / "below-a-file"))
        if self.suffixes:
            out.append(str(scratch / "wrong.suffix-xyz"))
        return out


class OutputDir(PathCheck):
    """A directory to write into: an existing writable directory or a new one under one."""

    kind = "output directory"

    def convert(self, text: str):
        self.check(text)
        return self.value(text)

    def check(self, text: str) -> None:
        if not text or "\0" in text:
            self.fail("a writable directory", text)
        path = Path(text)
        if path.exists():
            if not _writable_dir(path):
                self.fail("a writable directory", text)
            return
        if not _writable_dir(_nearest_existing(path)):
            self.fail(f"a directory under a writable one ({_nearest_existing(path)})", text)

    def bad_values(self, scratch: Path) -> list[str]:
        f = scratch / "a-file"
        f.write_text("x")
        return ["/dev/full", str(f), str(f / "below"), ""]


def _looks_binary(path: Path) -> bool:
    with open(path, "rb") as fh:
        head = fh.read(8192)
    if b"\0" in head:
        return True
    try:
        head.decode("utf-8")
    except UnicodeDecodeError as exc:
        return exc.start < len(head) - 4  # a multi-byte character cut by the 8 KiB window is fine
    return False


class InputFile(PathCheck):
    """An existing regular file I can read (UTF-8 text when ``text``), at most ``max_bytes``."""

    kind = "input file"

    def __init__(self, text: bool = True, suffixes: Iterable[str] = (), allow_stdin: bool = False,
                 max_bytes: int = 1 << 30, as_path: bool = False) -> None:
        super().__init__(as_path)
        self.text, self.suffixes = text, tuple(s.lower() for s in suffixes)
        self.allow_stdin, self.max_bytes = allow_stdin, max_bytes

    def describe(self) -> str:
        what = "a readable " + ("text file" if self.text else "file")
        if self.suffixes:
            what += " ending in " + "/".join(self.suffixes)
        return what + (" (or - for stdin)" if self.allow_stdin else "")

    def convert(self, text: str):
        if not (self.allow_stdin and text == "-"):
            self.check(text)
        return self.value(text)

    def check(self, text: str) -> None:
        path = self.named(text)
        try:
            st = path.stat()
        except OSError as exc:
            self.fail(f"{self.describe()} ({exc.strerror.lower()})", text)
        if not stat.S_ISREG(st.st_mode):
            self.fail(f"{self.describe()}, not a {'directory' if path.is_dir() else 'device'}",
                      text)
        if st.st_size > self.max_bytes:
            self.fail(f"{self.describe()} of at most {self.max_bytes} bytes "
                      f"({st.st_size} bytes)", text)
        try:
            binary = self.text and _looks_binary(path)
        except OSError as exc:
            self.fail(f"{self.describe()} ({exc.strerror.lower()})", text)
        if binary:
            self.fail(f"{self.describe()}, not binary data", text)

    def bad_values(self, scratch: Path) -> list[str]:
        d = scratch / "a-directory"
        d.mkdir(exist_ok=True)
        out = [str(scratch / "missing.file"), str(d), "/dev/null", ""]
        if self.text:
            b = scratch / ("binary" + (self.suffixes[0] if self.suffixes else ".bin"))
            b.write_bytes(bytes(range(256)) * 4)
            out.append(str(b))
        return out


class InputDir(PathCheck):
    """An existing directory."""

    kind = "input directory"

    def convert(self, text: str):
        if not text or not Path(text).is_dir():
            self.fail("an existing directory", text)
        return self.value(text)

    def bad_values(self, scratch: Path) -> list[str]:
        f = scratch / "a-file"
        f.write_text("x")
        return [str(scratch / "missing-dir"), str(f), ""]


class Text(Check):
    """Free text on one line: non-empty, no control characters, at most ``max_len`` characters."""

    kind = "text"

    def __init__(self, max_len: int = 200, what: str = "text") -> None:
        super().__init__()
        self.max_len, self.what = max_len, what

    def convert(self, text: str) -> str:
        if not text or len(text) > self.max_len or any(ord(c) < 32 or ord(c) == 127
                                                          for c in text):
            self.fail(f"{self.what}: 1 to {self.max_len} printable characters", text)
        return text

    def bad_values(self, scratch: Path) -> list[str]:
        return ["", "a\nb", "x" * (self.max_len + 1)]


class Parsed(Check):
    """A value parsed by a project function that raises UserError (``parse(text)``); ``bad`` are
    values it must refuse, given by whoever declares the option."""

    kind = "value"

    def __init__(self, parse: Callable[[str], object], bad: Iterable[str], kind: str = "value",
                 keep_text: bool = False, example: str | None = None) -> None:
        self.kind = kind
        super().__init__()
        self.parse, self.bad, self.keep_text, self._example = parse, tuple(bad), keep_text, example

    def example(self) -> str | None:
        return self._example

    def convert(self, text: str):
        value = self.parse(text)
        return text if self.keep_text else value

    def bad_values(self, scratch: Path) -> list[str]:
        return list(self.bad)


# Factories: what option declarations read like.
def number(lo: float | None = None, hi: float | None = None, unit: str = "",
           lo_open: bool = False, hi_open: bool = False) -> Number:
    """A finite float in [lo, hi] (or open ends), e.g. ``number(0, 3600, unit="s", lo_open=True)``."""
    return Number(lo, hi, unit, lo_open, hi_open)


def positive(unit: str = "", hi: float | None = None) -> Number:
    """A finite float > 0 (and <= ``hi``)."""
    return Number(0.0, hi, unit, lo_open=True)


def integer(lo: int | None = None, hi: int | None = None, unit: str = "") -> Integer:
    return Integer(lo, hi, unit)


def output_file(suffixes: Iterable[str] = (), allow_stdout: bool = False,
                make_parents: bool = False, as_path: bool = False,
                allow_empty: bool = False) -> OutputFile:
    """A file to write, checked before the run (``as_path``: give a Path, else the text as
    typed; ``allow_empty``: ``''`` means "none")."""
    return OutputFile(suffixes, allow_stdout, make_parents, as_path, allow_empty)


def output_dir(as_path: bool = False) -> OutputDir:
    return OutputDir(as_path)


def input_file(text: bool = True, suffixes: Iterable[str] = (), allow_stdin: bool = False,
               max_bytes: int = 1 << 30, as_path: bool = False) -> InputFile:
    """An existing readable file (``text``: not binary data), at most ``max_bytes``."""
    return InputFile(text, suffixes, allow_stdin, max_bytes, as_path)


def input_dir(as_path: bool = False) -> InputDir:
    return InputDir(as_path)


def text(max_len: int = 200, what: str = "text") -> Text:
    return Text(max_len, what)


def parsed(parse: Callable[[str], object], bad: Iterable[str], kind: str = "value",
           keep_text: bool = False, example: str | None = None) -> Parsed:
    """A check around a project parser that raises UserError; ``bad``: values it must refuse."""
    return Parsed(parse, bad, kind, keep_text, example)


def check_value(check: Check, text: str, what: str):
    """Apply ``check`` outside argparse (a derived default, a file named inside another file);
    a refusal is a UserError starting with ``what``."""
    try:
        return check(text)
    except argparse.ArgumentTypeError as exc:
        raise UserError(f"{what}: {exc}") from None


def is_checked(action: argparse.Action) -> bool:
    """Whether an option's values are validated by this layer (or restricted by ``choices``)."""
    return action.choices is not None or isinstance(action.type, Check)


def _os_error(path, exc: OSError) -> UserError:
    return UserError(f"{path}: cannot write: {exc.strerror or exc}")


def write_text(path, text_: str) -> None:
    """Write ``text_`` to ``path`` (``-``: stdout); an OS failure is a one-line UserError."""
    if str(path) == "-":
        sys.stdout.write(text_)
        return
    try:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        with open(path, "w", encoding="utf-8") as fh:
            fh.write(text_)
    except OSError as exc:
        raise _os_error(path, exc) from None


def write_bytes(path, data: bytes) -> None:
    try:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        with open(path, "wb") as fh:
            fh.write(data)
    except OSError as exc:
        raise _os_error(path, exc) from None

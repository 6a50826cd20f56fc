#!/usr/bin/env python3
"""Functions longer than a limit, in C++ and Python sources (a developer's check).

    python -m experiments.tools.function_lengths [PATH ...] [--over 80] [--check]

PATHs are files or folders (default: the repository); folders are searched for *.py, *.cpp,
*.cc, *.h and *.hpp, leaving out build trees, virtual environments and hidden folders. One line
per function longer than --over lines, longest first: `LINES  FILE:LINE  NAME`. A function's
length counts from its first line (`def`, or the C++ declaration's first token) to its last,
comments and blank lines included.

Python is read with `ast` (methods and nested functions too, each counted whole). C++ is read
by a heuristic without a compiler: comments, string and character literals and preprocessor
lines are blanked first, then braces are matched; a brace at namespace or class scope opens a
function body when the text before it looks like a declarator (it ends in `)`, maybe followed
by qualifiers, a trailing return type or a constructor's initializer list). Lambdas and local
classes count as part of the function around them.

With --check the exit status is 1 when any function is over the limit.
"""
from __future__ import annotations

import argparse
import ast
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

REPO = Path(__file__).resolve().parents[2]
CPP_SUFFIXES = {".cpp", ".cc", ".cxx", ".h", ".hpp"}
SKIPPED_DIRS = {"build", "out", "report", "node_modules", "__pycache__"}


@dataclass(frozen=True)
class Function:
    path: Path
    line: int    # first line, 1-based
    lines: int   # first to last line, inclusive
    name: str


# ------------------------------------------------------------------------------------- Python

def python_functions(path: Path, text: str) -> Iterator[Function]:
    tree = ast.parse(text, filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            yield Function(path, node.lineno, node.end_lineno - node.lineno + 1, node.name)


# ---------------------------------------------------------------------------------------- C++

_RAW_STRING = re.compile(r'R"([^()\\\s]{0,16})\(')


def blank_cpp(text: str) -> str:
    """`text` with comments, literals and preprocessor lines replaced by spaces, newlines kept
    (so that offsets and line numbers stay those of the file)."""
    out = list(text)

    def blank(begin: int, end: int) -> None:
        for k in range(begin, end):
            if out[k] != "\n":
                out[k] = " "

    i, n = 0, len(text)
    line_start = True  # only blanks since the last newline
    while i < n:
        ch = text[i]
        if line_start and ch == "#":  # a directive, with its continuation lines
            j = i
            while j < n and not (text[j] == "\n" and text[j - 1] != "\\"):
                j += 1
            blank(i, j)
            i = j
            continue
        if ch == "\n":
            line_start = True
            i += 1
            continue
        if not ch.isspace():
            line_start = False
        if text.startswith("//", i):
            j = text.find("\n", i)
            j = n if j < 0 else j
            blank(i, j)
            i = j
        elif text.startswith("/*", i):
            j = text.find("*/", i + 2)
            j = n if j < 0 else j + 2
            blank(i, j)
            i = j
        elif ch == "R" and (m := _RAW_STRING.match(text, i)) and not _ident_char(text, i - 1):
            j = text.find(")" + m.group(1) + '"', m.end())
            j = n if j < 0 else j + len(m.group(1)) + 2
            blank(i, j)
            i = j
        elif ch == '"' or (ch == "'" and not _ident_char(text, i - 1)):  # not 1'000 separators
            j = i + 1
            while j < n and text[j] != ch and text[j] != "\n":
                j += 2 if text[j] == "\\" else 1
            blank(i, j + 1)
            i = j + 1
        else:
            i += 1
    return "".join(out)


def _ident_char(text: str, i: int) -> bool:
    return 0 <= i < len(text) and (text[i].isalnum() or text[i] == "_")


_SCOPE_KEYWORD = re.compile(r"\b(namespace|class|struct|union|enum)\b")
_EXTERN_BLOCK = re.compile(r"\bextern\s*$")  # extern "C" {, its string blanked
_ACCESS_LABEL = re.compile(r"^\s*(public|protected|private)\s*:(?!:)")
_TRAILING_QUALIFIERS = re.compile(
    r"(\s*(const|volatile|noexcept|override|final|mutable|&&|&|=\s*0|"
    r"noexcept\s*\([^()]*\)|->\s*[\w:<>,\s*&]+))*\s*$")
_NAME_BEFORE_PAREN = re.compile(
    r"((?:[\w~]+\s*::\s*)*(?:operator\s*\(\s*\)|operator\s*[^\s(]+|[\w~]+))"
    r"\s*(?:<[^<>()]*>)?\s*$")


def _top_level_parens(header: str) -> list[tuple[int, int]]:
    """(open, close) offsets of the parenthesised groups of `header` at depth 0."""
    groups, depth, start = [], 0, -1
    for k, ch in enumerate(header):
        if ch == "(":
            if depth == 0:
                start = k
            depth += 1
        elif ch == ")" and depth > 0:
            depth -= 1
            if depth == 0:
                groups.append((start, k))
    return groups


def _declarator_name(header: str) -> str | None:
    """The function's name when `header` (the text before a `{`) declares a function body,
    else None."""
    groups = _top_level_parens(header)
    if not groups:
        return None
    # A constructor's initializer list: `X(args) : a_(x), b_{y}`: the declarator is the group
    # before the first single colon at depth 0 after a group.
    for open_, close in groups:
        rest = header[close + 1:]
        colon = re.match(r"\s*(noexcept\s*)?:(?!:)", rest)
        if colon:
            return _name_before(header, open_)
    last_open, last_close = groups[-1]
    if not _TRAILING_QUALIFIERS.fullmatch(header[last_close + 1:]):
        return None
    return _name_before(header, last_open)


def _name_before(header: str, open_: int) -> str | None:
    m = _NAME_BEFORE_PAREN.search(header[:open_])
    if not m:
        return None
    name = re.sub(r"\s+", "", m.group(1))
    if name in {"if", "for", "while", "switch", "catch", "return", "sizeof", "decltype",
                "alignas", "static_assert", "requires"}:
        return None
    return name


def _skip_braces(text: str, i: int) -> int:
    """Offset just past the brace that closes the one at `i`."""
    depth = 0
    for k in range(i, len(text)):
        if text[k] == "{":
            depth += 1
        elif text[k] == "}":
            depth -= 1
            if depth == 0:
                return k + 1
    return len(text)


def _in_initializer_list(header: str) -> bool:
    """True when `header` ends inside a constructor's initializer list, at a member's name
    (`X(args) : a_(x), b_`): a `{` there brace-initialises the member."""
    groups = _top_level_parens(header)
    for _, close in groups:
        if re.match(r"\s*(noexcept\s*)?:(?!:)", header[close + 1:]):
            return bool(re.search(r"[\w>]\s*$", header))
    return False


def cpp_functions(path: Path, text: str) -> Iterator[Function]:
    code = blank_cpp(text)
    yield from _scope_functions(path, text, code, 0, len(code))


def _scope_functions(path: Path, text: str, code: str, begin: int, end: int
                     ) -> Iterator[Function]:
    """Functions whose bodies open at namespace or class scope in code[begin:end]."""
    header_start, i, parens = begin, begin, 0
    while i < end:
        ch = code[i]
        if ch in "()":
            parens += 1 if ch == "(" else -1
        elif ch in ";}" and parens == 0:
            header_start = i + 1
        elif ch == "{" and parens == 0:
            header = _ACCESS_LABEL.sub("", code[header_start:i])
            close = _skip_braces(code, i)
            if _in_initializer_list(header):
                i = close  # a member's brace initializer: still the same header
                continue
            keyword = _SCOPE_KEYWORD.search(header)
            name = _declarator_name(header)
            if name is not None and not (keyword and keyword.group(1) == "namespace"):
                first = _first_code(code, header_start, i)
                yield Function(path, _line_of(text, first), _line_of(text, close - 1) -
                               _line_of(text, first) + 1, name)
            elif (keyword and "(" not in header) or _EXTERN_BLOCK.search(header):
                yield from _scope_functions(path, text, code, i + 1, close - 1)
            i = close
            header_start = i
            continue
        i += 1


def _first_code(code: str, begin: int, end: int) -> int:
    """Offset of the first character of code[begin:end] that is neither blank nor part of an
    access label."""
    k = begin
    while True:
        while k < end and code[k].isspace():
            k += 1
        m = _ACCESS_LABEL.match(code, k)
        if not m or m.end() > end:
            return k
        k = m.end()


def _line_of(text: str, offset: int) -> int:
    return text.count("\n", 0, offset) + 1


# ------------------------------------------------------------------------------------- driver

def source_files(paths: list[Path]) -> Iterator[Path]:
    for p in paths:
        if p.is_file():
            yield p
            continue
        for f in sorted(p.rglob("*")):
            rel = f.relative_to(p).parts[:-1]
            if any(part.startswith(".") or part in SKIPPED_DIRS or part.startswith("build")
                   for part in rel):
                continue
            if f.is_file() and (f.suffix == ".py" or f.suffix in CPP_SUFFIXES):
                yield f


def functions(path: Path) -> Iterator[Function]:
    text = path.read_text(encoding="utf-8", errors="replace")
    if path.suffix == ".py":
        return python_functions(path, text)
    return cpp_functions(path, text)


def _shown(path: Path) -> str:
    """`path` relative to the working directory when it lies below it."""
    try:
        return str(path.resolve().relative_to(Path.cwd()))
    except ValueError:
        return str(path)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="List C++ and Python functions longer than a limit.")
    p.add_argument("paths", nargs="*", type=Path,
                   help="files or folders (default: the repository)")
    p.add_argument("--over", type=int, default=80,
                   help="list functions longer than this many lines")
    p.add_argument("--check", action="store_true", help="exit 1 when any function is listed")
    a = p.parse_args(argv)
    found = []
    for f in source_files(a.paths or [REPO]):
        try:
            found.extend(fn for fn in functions(f) if fn.lines > a.over)
        except SyntaxError as e:
            print(f"function_lengths: {f}: {e}", file=sys.stderr)
            return 2
    found.sort(key=lambda fn: (-fn.lines, str(fn.path), fn.line))
    for fn in found:
        print(f"{fn.lines:5d}  {_shown(fn.path)}:{fn.line}  {fn.name}")
    print(f"{len(found)} function(s) over {a.over} lines")
    return 1 if a.check and found else 0


if __name__ == "__main__":
    sys.exit(main())

#!/usr/bin/env python3
"""Every document a source or doc names must exist in the repository.

Scans the tracked *.h, *.cpp, *.py, *.md, *.sh and *.txt files (git ls-files; every such file
under the root when it is not a git work tree) for references to Markdown documents of the
repository and reports each one that names no file, as FILE:LINE: 'PATH'. A reference is
 - a path whose first folder exists in the repository (docs/design.md, kernel/render/README.md,
   generators/README.md from kernel/data/), or
 - a bare upper-case name, by convention a repository's document (README.md and the like),
   except the command-line placeholders FILE, F, PATH, NAME, DIR, OUT.
A reference is found relative to the repository root or to the folder of the file that names
it. Not references: lower-case bare names (results.md, table.md) and paths under folders the
repository does not have (out/, report/): those are what the programs write; web addresses.

usage: check_doc_references.py [ROOT]     exit 1 and the list when a reference is missing
       check_doc_references.py --self-test   the check must catch a missing document
CTest runs both (tests/CMakeLists.txt, label layout).
"""
from __future__ import annotations

import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

SUFFIXES = (".h", ".cpp", ".py", ".md", ".sh", ".txt")
# A Markdown path: segments of letters, digits, '_', '-', '.', joined by '/'; not a part of a
# longer word or path (no word character, '/', '.', '-' or '<' right before it).
DOC_PATH = re.compile(r"(?<![\w/.\-<])((?:\.\./|\./)?(?:[\w\-.]+/)*[\w\-]+\.md)\b")
URL = re.compile(r"\b[a-z][a-z0-9+.\-]*://\S+")
PLACEHOLDERS = {"FILE", "F", "PATH", "NAME", "DIR", "OUT"}


def tracked_files(root: Path) -> list[Path]:
    try:
        out = subprocess.run(["git", "-C", str(root), "ls-files", "-z"], capture_output=True,
                             check=True).stdout.decode()
        names = [n for n in out.split("\0") if n]
    except (OSError, subprocess.CalledProcessError):
        names = [str(p.relative_to(root)) for p in root.rglob("*") if p.is_file()]
    return [root / n for n in sorted(names) if n.endswith(SUFFIXES) and (root / n).is_file()]


def tracked_dirs(root: Path, files: list[Path]) -> set[Path]:
    """Every folder that holds a tracked file, at any depth: folders the programs write (out/,
    report/) exist in a work tree too, but are not the repository's."""
    dirs = set()
    for f in files:
        for parent in f.parents:
            if parent == root:
                break
            dirs.add(parent)
    return dirs


def is_reference(ref: str, root: Path, folder: Path, dirs: set[Path]) -> bool:
    """Whether `ref` (a Markdown path named by a file in `folder`) means a repository document."""
    parts = ref.split("/")
    if len(parts) > 1:
        first = parts[0]
        return first in ("..", ".") or root / first in dirs or folder / first in dirs
    stem = ref[: -len(".md")]
    return stem.isupper() and stem not in PLACEHOLDERS


def missing_references(root: Path) -> list[str]:
    problems = []
    files = tracked_files(root)
    dirs = tracked_dirs(root, files)
    for path in files:
        try:
            lines = path.read_text(encoding="utf-8").splitlines()
        except UnicodeDecodeError:
            continue
        for number, line in enumerate(lines, 1):
            for match in DOC_PATH.finditer(URL.sub(" ", line)):
                ref = match.group(1)
                if not is_reference(ref, root, path.parent, dirs):
                    continue
                if not ((root / ref).is_file() or (path.parent / ref).is_file()):
                    problems.append(f"{path.relative_to(root)}:{number}: '{ref}'")
    return problems


def self_test() -> int:
    """A tree with one good and two missing references: exactly the two are reported."""
    # Spelt apart, so that this file itself cites no missing document.
    missing_doc, missing_readme = "DESIGN" + ".md", "kernel/x/" + "README.md"
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        (root / "docs").mkdir()
        (root / "docs" / "design.md").write_text("# design\n")
        (root / "kernel").mkdir()
        (root / "kernel" / "a.h").write_text(
            "// Semantics: docs/design.md.\n"
            f"// Frame semantics: {missing_doc}, \"Frames\".\n"
            f"// See https://example.org/README.md and {missing_readme}.\n"
            "// Writes results.md and out/FILE.md; --out FILE.md.\n")
        got = missing_references(root)
        want = [f"kernel/a.h:2: '{missing_doc}'", f"kernel/a.h:3: '{missing_readme}'"]
        if got != want:
            print(f"self-test: expected {want}, got {got}", file=sys.stderr)
            return 1
    print("self-test: a missing document is reported with its file and line")
    return 0


def main(argv: list[str]) -> int:
    if argv[1:] == ["--self-test"]:
        return self_test()
    root = Path(argv[1] if len(argv) > 1 else Path(__file__).resolve().parents[2])
    problems = missing_references(root)
    for p in problems:
        print(f"{p}: no such document in the repository", file=sys.stderr)
    if problems:
        print(f"{len(problems)} reference(s) to missing documents", file=sys.stderr)
        return 1
    print(f"every document reference in {len(tracked_files(root))} files exists")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))

"""The sortlast Python package: the installed one, or else the one a build tree holds.

bootstrap.sh points its venv at build/python (a .pth file), and `pip install .` installs the
package; a bare checkout with a build tree and no venv set-up still works through
import_sortlast(), which loads BUILD/python/sortlast by its path."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType


def import_sortlast(build: Path, prefer_build: bool = False) -> ModuleType:
    """`import sortlast`, falling back to the package in `build`/python (ImportError when
    neither exists). With prefer_build, the build tree's package when it has one (a tool timing
    the binary of that tree renders with its module too), else the installed one."""
    init = Path(build) / "python" / "sortlast" / "__init__.py"
    if "sortlast" in sys.modules:
        return sys.modules["sortlast"]
    if not (prefer_build and init.is_file()):
        try:
            import sortlast
            return sortlast
        except ImportError:
            pass
    if not init.is_file():
        raise ImportError(f"sortlast is neither installed nor built in {init.parent.parent} "
                          "(bash bootstrap.sh build)")
    spec = importlib.util.spec_from_file_location("sortlast", init,
                                                  submodule_search_locations=[str(init.parent)])
    module = importlib.util.module_from_spec(spec)
    sys.modules["sortlast"] = module  # before running it: its own imports find it there
    spec.loader.exec_module(module)
    return module

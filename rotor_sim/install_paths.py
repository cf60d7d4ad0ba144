"""Where the installed package keeps its files and executables (no ROS imports).

Three install layouts meet here:

* the source tree (an editable ``pip install -e .``, the tests): ``<checkout>/<subdir>``;
* ``colcon build`` (``ament_python``): data under ``<prefix>/share/sh60_rotor/``,
  console scripts under ``<prefix>/lib/sh60_rotor/`` (``setup.cfg``'s ``install_scripts``,
  where ``ros2 run`` looks), the prefix known to the ament index (``AMENT_PREFIX_PATH``
  after ``source install/setup.bash``);
* a plain ``pip install``: data under ``sys.prefix/share/sh60_rotor/``, scripts in
  ``sys.prefix/bin``.

The ament index is asked through ``ament_index_python`` where it is installed, else
``AMENT_PREFIX_PATH`` is read the way it reads it (the prefixes holding
``share/ament_index/resource_index/packages/sh60_rotor``).
"""
from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

#: the ROS package name (package.xml)
PACKAGE = "sh60_rotor"

__all__ = ["PACKAGE", "ament_prefixes", "executable", "share_dirs"]


def ament_prefixes() -> list[Path]:
    """Install prefixes of this package known to the ament index (first: the overlay
    sourced last), without duplicates; empty when nothing is sourced."""
    found: list[Path] = []
    try:                                      # optional: pure Python, ships with ROS 2
        from ament_index_python.packages import PackageNotFoundError, get_package_prefix
        try:
            found.append(Path(get_package_prefix(PACKAGE)))
        except (PackageNotFoundError, ValueError, LookupError, OSError):   # OSError: no index
            pass
    except ImportError:
        pass
    for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        marker = Path(p) / "share" / "ament_index" / "resource_index" / "packages" / PACKAGE
        if p and marker.is_file() and Path(p) not in found:
            found.append(Path(p))
    return found


def share_dirs(subdir: str) -> list[Path]:
    """Candidate directories of ``<share>/sh60_rotor/<subdir>`` in lookup order: the source
    tree, the ament prefixes, this interpreter's prefixes, and the colcon layout around
    this module (``<prefix>/lib/pythonX.Y/site-packages/rotor_sim``). Existing or not; the
    caller takes the first that holds what it needs."""
    here = Path(__file__).resolve().parent
    dirs = [here.parent / subdir]
    prefixes = [*ament_prefixes(), Path(sys.prefix), Path(sys.base_prefix)]
    if len(here.parents) > 3:
        prefixes.append(here.parents[3])
    dirs += [p / "share" / PACKAGE / subdir for p in prefixes]
    out: list[Path] = []
    for d in dirs:
        if d not in out:
            out.append(d)
    return out


def executable(name: str) -> str:
    """The installed console script ``name``: ``sys.prefix/bin`` (pip, the venv), then
    ``<prefix>/lib/sh60_rotor`` of each ament prefix (colcon; ``ros2 run`` looks there),
    then ``PATH``.

    Raises
    ------
    FileNotFoundError
        Naming every place looked in.
    """
    candidates = [Path(sys.prefix) / "bin" / name]
    candidates += [p / "lib" / PACKAGE / name for p in ament_prefixes()]
    for c in candidates:
        if c.is_file() and os.access(c, os.X_OK):
            return str(c)
    found = shutil.which(name)
    if found is None:
        raise FileNotFoundError(f"{name} not installed: looked in "
                                + ", ".join(str(c.parent) for c in candidates)
                                + " and PATH (colcon: source install/setup.bash first)")
    return found

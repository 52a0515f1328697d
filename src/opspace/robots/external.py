"""Robot descriptions from other packages: the ``example-robot-data`` collection.

``example-robot-data`` (PyPI, a dependency of opspace) is a *cmeel* wheel: it has no Python
module, only files under ``site-packages/cmeel.prefix/share/example-robot-data/robots/``.
The same folder is ``<prefix>/share/example-robot-data/robots`` when the package comes from
conda-forge, robotpkg or ROS. It is looked up, in order:

1. through the installed distribution's own file list (``importlib.metadata``), which is
   right wherever pip put it;
2. as ``cmeel.prefix/share/...`` under every ``sys.path`` entry (cmeel's own convention);
3. as ``share/example-robot-data/robots`` under ``sys.prefix`` and every entry of
   ``$AMENT_PREFIX_PATH`` and ``$CMAKE_PREFIX_PATH`` (conda, robotpkg, ROS).

Only kinematics and inertias are read (``pin.buildModelFromUrdf``); the meshes the URDFs
name are never opened.
"""

from __future__ import annotations

import importlib.metadata
import os
import sys
from pathlib import Path

from ..core.errors import ModelError

PACKAGE = "example-robot-data"
SHARE = Path("share") / "example-robot-data" / "robots"
CMEEL = Path("cmeel.prefix") / SHARE


def _from_distribution() -> Path | None:
    try:
        dist = importlib.metadata.distribution(PACKAGE)
    except importlib.metadata.PackageNotFoundError:
        return None
    path = Path(str(dist.locate_file(CMEEL)))
    return path.resolve() if path.is_dir() else None


def _candidates() -> list[Path]:
    out = [Path(p) / CMEEL for p in sys.path if p]
    prefixes = [sys.prefix]
    for var in ("AMENT_PREFIX_PATH", "CMAKE_PREFIX_PATH"):
        prefixes += [p for p in os.environ.get(var, "").split(os.pathsep) if p]
    out += [Path(p) / SHARE for p in prefixes]
    return out


def example_robot_data_dir() -> Path:
    """The ``robots`` folder of example-robot-data (see the module docstring)."""
    found = _from_distribution()
    if found is not None:
        return found
    for path in _candidates():
        if path.is_dir():
            return path.resolve()
    raise ModelError(f"this robot needs the {PACKAGE} package, which was not found "
                     f"(looked for {CMEEL} on sys.path and {SHARE} under sys.prefix, "
                     f"$AMENT_PREFIX_PATH, $CMAKE_PREFIX_PATH): pip install {PACKAGE}")


def example_robot_data_urdf(relative: str) -> Path:
    """A URDF of example-robot-data by its path inside the ``robots`` folder."""
    path = example_robot_data_dir() / relative
    if not path.is_file():
        raise ModelError(f"{PACKAGE} has no {relative} (a different version of the package? "
                         f"looked in {path.parent})")
    return path

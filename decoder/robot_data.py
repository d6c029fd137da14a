"""Where a robot's URDF is: the example-robot-data search, without Pinocchio.

:func:`find_urdf` and :func:`robot_data_dirs` are what :class:`decoder.kinematics.RobotModel`
builds its model from, and what the browser view (:mod:`gesture_bridge_view`) loads the
meshes from: the view runs where Pinocchio need not be installed, so the search lives
here, beside the config, and :mod:`decoder.kinematics` re-exports it.
"""

from __future__ import annotations

import os
import site
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

from decoder.errors import DecoderError

__all__ = ["ENV_ROBOT_DATA", "UrdfNotFoundError", "find_urdf", "robot_data_dirs"]

ENV_ROBOT_DATA = "GB_ROBOT_DATA"
"""Environment variable: extra example-robot-data ``robots`` directories (os.pathsep list)."""

_ERD_SUBDIR = Path("share") / "example-robot-data" / "robots"


class UrdfNotFoundError(DecoderError, FileNotFoundError):
    """No URDF for a model. ``searched`` lists every file path tried, with where it came from."""

    def __init__(self, description: str, urdf: str, searched: Sequence[tuple[Path, str]]) -> None:
        self.description = description
        self.urdf = urdf
        self.searched = tuple(searched)
        lines = [
            f"URDF {description}/{urdf} of example-robot-data not found; searched:",
            *(f"  {path}  ({origin})" for path, origin in self.searched),
            (
                "Install example-robot-data (pip install example-robot-data), set "
                f"{ENV_ROBOT_DATA} to a directory holding <description>/<urdf>, or give "
                "model.urdf as a file path."
            ),
        ]
        super().__init__("\n".join(lines))


def robot_data_dirs(env: Mapping[str, str] | None = None) -> list[tuple[Path, str]]:
    """Candidate example-robot-data ``robots`` directories, in search order, with their origin.

    1. each entry of ``$GB_ROBOT_DATA`` (the directory itself and ``<entry>/share/
       example-robot-data/robots``);
    2. the cmeel prefix of the installed wheels: ``<site-packages>/cmeel.prefix/share/
       example-robot-data/robots`` next to the ``cmeel`` module and in every site-packages
       directory of this interpreter;
    3. ``<sys.prefix>/share/example-robot-data/robots`` (conda, robotpkg in a prefix);
    4. each entry of ``$ROS_PACKAGE_PATH`` (the entry itself, ``<entry>/example-robot-data/
       robots``), then ``$AMENT_PREFIX_PATH`` and ``$CMAKE_PREFIX_PATH`` prefixes;
    5. ``/opt/openrobots``, ``/usr/local`` and ``/usr`` prefixes.

    Directories are listed whether or not they exist; duplicates are dropped.
    """
    env = os.environ if env is None else env
    out: list[tuple[Path, str]] = []

    def add(path: Path | str, origin: str) -> None:
        out.append((Path(path), origin))

    for entry in _split_paths(env.get(ENV_ROBOT_DATA, "")):
        add(entry, f"${ENV_ROBOT_DATA}")
        add(Path(entry) / _ERD_SUBDIR, f"${ENV_ROBOT_DATA}")

    try:
        import cmeel  # optional: present when the wheels come from cmeel

        add(
            Path(cmeel.__file__).resolve().parents[1] / "cmeel.prefix" / _ERD_SUBDIR,
            "cmeel prefix of the cmeel module",
        )
    except ImportError:
        pass
    site_dirs: list[str] = []
    try:
        site_dirs += site.getsitepackages()
    except AttributeError:  # some embedded interpreters lack it
        pass
    user_site = site.getusersitepackages() if hasattr(site, "getusersitepackages") else None
    if isinstance(user_site, str):
        site_dirs.append(user_site)
    site_dirs += [p for p in sys.path if p.endswith(("site-packages", "dist-packages"))]
    for sp in site_dirs:
        add(Path(sp) / "cmeel.prefix" / _ERD_SUBDIR, "cmeel prefix in site-packages")

    for prefix, origin in ((sys.prefix, "sys.prefix"), (sys.base_prefix, "sys.base_prefix")):
        add(Path(prefix) / _ERD_SUBDIR, origin)

    for entry in _split_paths(env.get("ROS_PACKAGE_PATH", "")):
        add(entry, "$ROS_PACKAGE_PATH")
        add(Path(entry) / "example-robot-data" / "robots", "$ROS_PACKAGE_PATH")
    for var in ("AMENT_PREFIX_PATH", "CMAKE_PREFIX_PATH"):
        for entry in _split_paths(env.get(var, "")):
            add(Path(entry) / _ERD_SUBDIR, f"${var}")
    for prefix in ("/opt/openrobots", "/usr/local", "/usr"):
        add(Path(prefix) / _ERD_SUBDIR, "system prefix")

    seen: set[Path] = set()
    unique = []
    for path, origin in out:
        key = Path(os.path.normpath(path))
        if key not in seen:
            seen.add(key)
            unique.append((key, origin))
    return unique


def _split_paths(value: str) -> list[str]:
    return [p for p in value.split(os.pathsep) if p]


def find_urdf(
    description: str,
    urdf: str,
    *,
    env: Mapping[str, str] | None = None,
    search_dirs: Sequence[Path] | None = None,
) -> Path:
    """The URDF file ``<robots dir>/<description>/<urdf>`` of example-robot-data.

    Searches ``search_dirs`` if given, else :func:`robot_data_dirs` (``env`` defaults to
    ``os.environ``). A bare file name ``urdf`` is also looked up in ``<description>/urdf/``.
    Raises :class:`UrdfNotFoundError` naming every path tried.
    """
    dirs = (
        [(Path(d), "search_dirs") for d in search_dirs]
        if search_dirs is not None
        else robot_data_dirs(env)
    )
    rel = [Path(description) / urdf]
    if len(Path(urdf).parts) == 1:
        rel.append(Path(description) / "urdf" / urdf)
    searched: list[tuple[Path, str]] = []
    for root, origin in dirs:
        for r in rel:
            candidate = root / r
            if candidate.is_file():
                return candidate
            searched.append((candidate, origin))
    raise UrdfNotFoundError(description, urdf, searched)

"""The optional extras of the install and what each subcommand needs from them.

``pip install gesture-bridge`` is the controller side only (no Pinocchio, no CAN stack):
it drives a decoder that runs elsewhere, in a venv with ``gesture-bridge[decoder]``.
A subcommand whose extra is absent ends with one line that names the extra, instead of
an ImportError traceback from deep inside the decoder. The check asks
:func:`importlib.util.find_spec`, so it imports nothing.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util

#: extra → (import name, distribution name) of what it brings, as pyproject.toml lists them;
#: no import name: a data-only distribution (example-robot-data 6 ships URDFs, no module),
#: looked up in the package metadata.
EXTRAS: dict[str, tuple[tuple[str | None, str], ...]] = {
    "decoder": (("pinocchio", "pin"), (None, "example-robot-data"),
                ("can", "python-can"), ("can_remote", "python-can-remote"),
                ("canopen", "canopen")),
    "camera": (("mediapipe", "mediapipe"), ("cv2", "opencv-contrib-python")),
    "view": (("viser", "viser"), ("yourdfpy", "yourdfpy"), ("collada", "pycollada")),
    "plots": (("matplotlib", "matplotlib"),),
}

#: Why an extra exists, said in the error line.
PURPOSE: dict[str, str] = {
    "decoder": "the robot side (Pinocchio kinematics, the CAN drive bus)",
    "camera": "the camera: and video: sources (MediaPipe; numpy < 2, so a venv without "
              "the decoder extra)",
    "view": "the browser view (viser, and yourdfpy and pycollada for the robot's meshes)",
    "plots": "PNG plots of the benchmarks and evaluations (matplotlib)",
}


def missing(extra: str) -> list[str]:
    """Distribution names of ``extra`` that this interpreter cannot import."""
    out = []
    for module, dist in EXTRAS[extra]:
        try:
            if module is None:
                found = bool(importlib.metadata.distribution(dist))
            else:
                found = importlib.util.find_spec(module) is not None
        except (ImportError, ValueError):  # PackageNotFoundError is an ImportError
            found = False
        if not found:
            out.append(dist)
    return out


def missing_message(extra: str, what: str) -> str | None:
    """None when ``extra`` is installed, else the one line to print: ``what`` needs it,
    which packages are missing, and the pip command that brings them."""
    absent = missing(extra)
    if not absent:
        return None
    return (f"{what} needs the {extra!r} extra, {PURPOSE[extra]}: "
            f"pip install 'gesture-bridge[{extra}]' (missing: {', '.join(absent)})")

"""One exception base for the controller side: every public exception of gesture_bridge is a
GestureBridgeError, and keeps its built-in base so no ``except`` changes meaning."""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import gesture_bridge
from gesture_bridge.errors import GestureBridgeError


def controller_exceptions() -> dict[str, type[BaseException]]:
    found: dict[str, type[BaseException]] = {}
    for info in pkgutil.walk_packages(gesture_bridge.__path__, "gesture_bridge."):
        module = importlib.import_module(info.name)
        for name, obj in vars(module).items():
            if (inspect.isclass(obj) and issubclass(obj, BaseException)
                    and obj.__module__ == info.name and not name.startswith("_")):
                found[f"{info.name}.{name}"] = obj
    return found


def test_every_public_controller_exception_derives_from_gesture_bridge_error() -> None:
    found = controller_exceptions()
    assert len(found) >= 10, sorted(found)
    outside = sorted(name for name, cls in found.items()
                     if not issubclass(cls, GestureBridgeError))
    assert outside == [], outside


def test_each_keeps_its_builtin_base() -> None:
    found = controller_exceptions()
    expected = {
        "gesture_bridge.vocabulary.units.QuantityError": ValueError,
        "gesture_bridge.control.program.ProgramError": ValueError,
        "gesture_bridge.sources.performer.script.ScriptError": ValueError,
        "gesture_bridge.tracking.calibration.CalibrationError": ValueError,
        "gesture_bridge.tracking.cell.CellError": ValueError,
        "gesture_bridge.sources.base.SourceSpecError": ValueError,
        "gesture_bridge.sources.base.SourceConnectionError": ConnectionError,
    }
    for name, base in expected.items():
        assert issubclass(found[name], base), name

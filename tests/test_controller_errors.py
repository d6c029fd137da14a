"""One exception base for the controller side: every public exception of gesture_bridge is a
GestureBridgeError, and keeps its built-in base so no ``except`` changes meaning."""

from __future__ import annotations

from conftest import exceptions_of

import gesture_bridge
from gesture_bridge.errors import GestureBridgeError


def test_every_public_controller_exception_derives_from_gesture_bridge_error() -> None:
    found = exceptions_of(gesture_bridge)
    assert len(found) >= 10, sorted(found)
    outside = sorted(name for name, cls in found.items()
                     if not issubclass(cls, GestureBridgeError))
    assert outside == [], outside


def test_each_keeps_its_builtin_base() -> None:
    found = exceptions_of(gesture_bridge)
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

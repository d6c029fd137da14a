"""One exception base for the decoder side: every decoder exception is a DecoderError."""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import decoder
from decoder import protocol
from decoder.errors import DecoderError


def decoder_exceptions() -> dict[str, type[BaseException]]:
    found: dict[str, type[BaseException]] = {}
    for info in pkgutil.walk_packages(decoder.__path__, "decoder."):
        module = importlib.import_module(info.name)
        for name, obj in vars(module).items():
            if (inspect.isclass(obj) and issubclass(obj, BaseException)
                    and obj.__module__ == info.name):
                found[f"{info.name}.{name}"] = obj
    return found


def test_every_decoder_exception_derives_from_decoder_error_but_the_wires() -> None:
    found = decoder_exceptions()
    assert len(found) >= 10, sorted(found)
    outside = sorted(name for name, cls in found.items() if not issubclass(cls, DecoderError))
    assert outside == ["decoder.protocol.ProtocolError"]
    assert not issubclass(protocol.ProtocolError, DecoderError)  # the wire's, both sides'


def test_each_keeps_its_builtin_base_so_no_except_changes_meaning() -> None:
    found = decoder_exceptions()
    expected = {
        "decoder.robot_config.RobotConfigError": ValueError,
        "decoder.kinematics.UrdfNotFoundError": FileNotFoundError,
        "decoder.servo.JogError": ValueError,
        "decoder.drives.DrivesError": RuntimeError,
        "decoder.can.frames.CanFrameError": ValueError,
        "decoder.can.master.DriveError": RuntimeError,
        "decoder.can.bringup.BringUpError": RuntimeError,
    }
    for name, base in expected.items():
        assert issubclass(found[name], base), name
    for name in ("decoder.motion.MotionError", "decoder.robot.RobotError"):
        assert not issubclass(found[name], (ValueError, RuntimeError)), name

"""One exception base for the decoder side: every decoder exception is a DecoderError."""

from __future__ import annotations

from conftest import exceptions_of

import decoder
from decoder import protocol
from decoder.errors import DecoderError


def test_every_decoder_exception_derives_from_decoder_error_but_the_wires() -> None:
    found = exceptions_of(decoder)
    assert len(found) >= 10, sorted(found)
    outside = sorted(name for name, cls in found.items() if not issubclass(cls, DecoderError))
    assert outside == ["decoder.protocol.ProtocolError"]
    assert not issubclass(protocol.ProtocolError, DecoderError)  # the wire's, both sides'


def test_each_keeps_its_builtin_base_so_no_except_changes_meaning() -> None:
    found = exceptions_of(decoder)
    expected = {
        "decoder.robot_config.RobotConfigError": ValueError,
        "decoder.robot_data.UrdfNotFoundError": FileNotFoundError,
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

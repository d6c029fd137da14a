"""The decoder side's exception base: every exception the decoder raises derives from it.

:class:`DecoderError` lets a caller (the daemon, a tool, a test) catch "anything the
decoder refused or failed at" in one clause. Each decoder exception keeps the built-in
base it had before as a second base, so no existing ``except ValueError`` (or
``RuntimeError``, ``FileNotFoundError``) changes meaning::

    DecoderError
    ├── RobotConfigError (ValueError)     decoder.robot_config: a robot config is invalid
    ├── UrdfNotFoundError (FileNotFoundError)  decoder.kinematics: no URDF for a model
    ├── MotionError                       decoder.motion: a motion the planner refuses
    ├── JogError (ValueError)             decoder.servo: a jog, servo target or plan refused
    ├── RobotError                        decoder.robot: a request the robot refuses
    ├── DrivesError (RuntimeError)        decoder.drives: the drive process failed
    ├── CanFrameError (ValueError)           decoder.can.frames: a CAN frame malformed
    ├── DriveError (RuntimeError)         decoder.can.master: the drives did not obey
    └── BringUpError (RuntimeError)       decoder.can.bringup: a node not brought up

:class:`decoder.protocol.ProtocolError` stands outside this tree on purpose: the protocol
module is the wire, shared by both sides (the controller parses its replies and checks its
bindings with it) and imports nothing else of the project, so its one exception belongs to
the wire, not to the decoder. Catch ``(DecoderError, ProtocolError)`` for both.

Exceptions of the libraries underneath (python-can's ``CanError``, canopen's
``SdoAbortedError``, Pinocchio's) are not wrapped where they only pass through.
"""

from __future__ import annotations

__all__ = ["DecoderError"]


class DecoderError(Exception):
    """Base of every exception the decoder raises (see the module docstring)."""

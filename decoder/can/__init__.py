"""The drive bus: CANopen CiA 402 drives over python-can, master and simulated drives."""

from decoder.can.cia402 import Cia402State, Command
from decoder.can.drive_sim import DriveParams, SimulatedDrive, SimulatedDriveRack
from decoder.can.frames import CanFrameError, NmtState
from decoder.can.master import DriveBus, DriveError

__all__ = [
    "Cia402State",
    "Command",
    "DriveBus",
    "DriveError",
    "DriveParams",
    "CanFrameError",
    "NmtState",
    "SimulatedDrive",
    "SimulatedDriveRack",
]

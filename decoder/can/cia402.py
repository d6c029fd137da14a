"""CiA 402 power state machine: controlword commands, state transitions, statusword bits.

Pure and shared by both ends of the drive bus: the simulated drive runs the machine
(:class:`PowerStateMachine`), the master decodes the statuswords the drives report
(:func:`decode_statusword`) and encodes the controlwords it commands (``CW_*``).

The numbers are those of CiA 402 (IEC 61800-7-201), "device control":

Controlword (object 0x6040), bits 7, 3, 2, 1, 0 select the command (x = ignored)::

    command                        bit 7  3  2  1  0   transitions
    shutdown                           0  x  1  1  0   2, 6, 8
    switch on / disable operation      0  0  1  1  1   3, 5
    enable operation                   0  1  1  1  1   4, 16 (and 3+4 from READY)
    disable voltage                    0  x  x  0  x   7, 9, 10, 12
    quick stop                         0  x  0  1  x   7, 10, 11
    fault reset                      0->1  x  x  x  x   15 (rising edge, in FAULT only)

Statusword (object 0x6041), the state is read through a mask over bits 6, 5, 3, 2, 1, 0::

    state                     mask    value   (bit 6 switch on disabled, 5 quick stop,
    NOT_READY_TO_SWITCH_ON    0x004F  0x0000   3 fault, 2 operation enabled,
    SWITCH_ON_DISABLED        0x004F  0x0040   1 switched on, 0 ready to switch on)
    READY_TO_SWITCH_ON        0x006F  0x0021
    SWITCHED_ON               0x006F  0x0023
    OPERATION_ENABLED         0x006F  0x0027
    QUICK_STOP_ACTIVE         0x006F  0x0007
    FAULT_REACTION_ACTIVE     0x004F  0x000F
    FAULT                     0x004F  0x0008

The other statusword bits: 4 voltage enabled, 7 warning, 9 remote (controlword is
processed), 10 target reached, 11 internal limit active, 12 and 13 operation-mode
specific (in cyclic synchronous position: 12 "drive follows the command value",
13 following error).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass


class Cia402State(enum.Enum):
    """A state of the CiA 402 power state machine."""

    NOT_READY_TO_SWITCH_ON = "NOT_READY_TO_SWITCH_ON"
    SWITCH_ON_DISABLED = "SWITCH_ON_DISABLED"
    READY_TO_SWITCH_ON = "READY_TO_SWITCH_ON"
    SWITCHED_ON = "SWITCHED_ON"
    OPERATION_ENABLED = "OPERATION_ENABLED"
    QUICK_STOP_ACTIVE = "QUICK_STOP_ACTIVE"
    FAULT_REACTION_ACTIVE = "FAULT_REACTION_ACTIVE"
    FAULT = "FAULT"


class Command(enum.Enum):
    """A device-control command, as decoded from a controlword.

    ``SWITCH_ON`` and "disable operation" share one bit pattern (0x07): from
    READY_TO_SWITCH_ON it switches on (transition 3), from OPERATION_ENABLED it disables
    operation (transition 5). ``ENABLE_OPERATION`` (0x0F) from READY_TO_SWITCH_ON is
    "switch on + enable operation" (transitions 3 then 4). ``FAULT_RESET`` is any word
    with bit 7 set; it acts only on a rising edge of bit 7 and only in FAULT.
    """

    SHUTDOWN = "SHUTDOWN"
    SWITCH_ON = "SWITCH_ON"
    ENABLE_OPERATION = "ENABLE_OPERATION"
    DISABLE_VOLTAGE = "DISABLE_VOLTAGE"
    QUICK_STOP = "QUICK_STOP"
    FAULT_RESET = "FAULT_RESET"


MODE_NONE = 0
"""Modes of operation (object 0x6060) value "no mode assigned"."""
MODE_CSP = 8
"""Modes of operation (object 0x6060) value "cyclic synchronous position", the only mode
of the drives of this bus."""

# Canonical controlwords the master sends.
CW_DISABLE_VOLTAGE = 0x0000
CW_QUICK_STOP = 0x0002
CW_SHUTDOWN = 0x0006
CW_SWITCH_ON = 0x0007
CW_DISABLE_OPERATION = 0x0007
CW_ENABLE_OPERATION = 0x000F
CW_FAULT_RESET = 0x0080

CONTROLWORD_FAULT_RESET_BIT = 0x0080

# Statusword bits.
SW_READY_TO_SWITCH_ON = 1 << 0
SW_SWITCHED_ON = 1 << 1
SW_OPERATION_ENABLED = 1 << 2
SW_FAULT = 1 << 3
SW_VOLTAGE_ENABLED = 1 << 4
SW_QUICK_STOP = 1 << 5
SW_SWITCH_ON_DISABLED = 1 << 6
SW_WARNING = 1 << 7
SW_REMOTE = 1 << 9
SW_TARGET_REACHED = 1 << 10
SW_INTERNAL_LIMIT = 1 << 11
SW_FOLLOWS_COMMAND = 1 << 12  # CSP: drive follows the command value
SW_FOLLOWING_ERROR = 1 << 13  # CSP: following error

#: (mask, value, state) per CiA 402, in the order of the table above.
STATE_PATTERNS: tuple[tuple[int, int, Cia402State], ...] = (
    (0x004F, 0x0000, Cia402State.NOT_READY_TO_SWITCH_ON),
    (0x004F, 0x0040, Cia402State.SWITCH_ON_DISABLED),
    (0x006F, 0x0021, Cia402State.READY_TO_SWITCH_ON),
    (0x006F, 0x0023, Cia402State.SWITCHED_ON),
    (0x006F, 0x0027, Cia402State.OPERATION_ENABLED),
    (0x006F, 0x0007, Cia402State.QUICK_STOP_ACTIVE),
    (0x004F, 0x000F, Cia402State.FAULT_REACTION_ACTIVE),
    (0x004F, 0x0008, Cia402State.FAULT),
)

#: The statusword bits 0..6 of each state (the pattern value; other bits zero).
STATE_BITS: dict[Cia402State, int] = {state: value for _, value, state in STATE_PATTERNS}

#: States in which the drive function is off and the brake holds: what "disabled" means
#: for a category 0 stop (the power stage is not, or no longer, driving the joint).
DISABLED_STATES: frozenset[Cia402State] = frozenset(
    {
        Cia402State.NOT_READY_TO_SWITCH_ON,
        Cia402State.SWITCH_ON_DISABLED,
        Cia402State.FAULT,
    }
)

#: States in which the drive is powered and may move the joint.
POWERED_STATES: frozenset[Cia402State] = frozenset(
    {
        Cia402State.OPERATION_ENABLED,
        Cia402State.QUICK_STOP_ACTIVE,
        Cia402State.FAULT_REACTION_ACTIVE,
    }
)


def _build_state_table() -> tuple[Cia402State | None, ...]:
    """State for each value of statusword bits 0..6 (None where no pattern matches)."""
    table: list[Cia402State | None] = []
    for low in range(128):
        found = [state for mask, value, state in STATE_PATTERNS if low & mask == value]
        assert len(found) <= 1, f"overlapping CiA 402 patterns for 0x{low:02X}"
        table.append(found[0] if found else None)
    return tuple(table)


_STATE_TABLE = _build_state_table()


def state_from_statusword(statusword: int) -> Cia402State | None:
    """The power state a statusword encodes, or None if its bits match no CiA 402 state.

    Fast path for the master's bus listener (a table lookup on bits 0..6).
    """
    return _STATE_TABLE[statusword & 0x7F]


def decode_controlword(controlword: int) -> Command:
    """The command a controlword selects (bits 7, 3, 2, 1, 0; see the module table).

    Raises ValueError if the word is not an unsigned 16-bit integer.
    """
    if not 0 <= controlword <= 0xFFFF:
        raise ValueError(f"controlword must be in 0..0xFFFF, got {controlword!r}")
    if controlword & CONTROLWORD_FAULT_RESET_BIT:
        return Command.FAULT_RESET
    if controlword & 0x0002 == 0:
        return Command.DISABLE_VOLTAGE
    if controlword & 0x0004 == 0:
        return Command.QUICK_STOP
    if controlword & 0x0001 == 0:
        return Command.SHUTDOWN
    if controlword & 0x0008 == 0:
        return Command.SWITCH_ON
    return Command.ENABLE_OPERATION


_S = Cia402State
_C = Command

#: Command-driven transitions (CiA 402 numbers in comments); absent pairs leave the state.
TRANSITIONS: dict[tuple[Cia402State, Command], Cia402State] = {
    (_S.SWITCH_ON_DISABLED, _C.SHUTDOWN): _S.READY_TO_SWITCH_ON,  # 2
    (_S.READY_TO_SWITCH_ON, _C.SWITCH_ON): _S.SWITCHED_ON,  # 3
    (_S.READY_TO_SWITCH_ON, _C.ENABLE_OPERATION): _S.OPERATION_ENABLED,  # 3 + 4
    (_S.SWITCHED_ON, _C.ENABLE_OPERATION): _S.OPERATION_ENABLED,  # 4
    (_S.OPERATION_ENABLED, _C.SWITCH_ON): _S.SWITCHED_ON,  # 5 (disable operation)
    (_S.SWITCHED_ON, _C.SHUTDOWN): _S.READY_TO_SWITCH_ON,  # 6
    (_S.READY_TO_SWITCH_ON, _C.DISABLE_VOLTAGE): _S.SWITCH_ON_DISABLED,  # 7
    (_S.READY_TO_SWITCH_ON, _C.QUICK_STOP): _S.SWITCH_ON_DISABLED,  # 7
    (_S.OPERATION_ENABLED, _C.SHUTDOWN): _S.READY_TO_SWITCH_ON,  # 8
    (_S.OPERATION_ENABLED, _C.DISABLE_VOLTAGE): _S.SWITCH_ON_DISABLED,  # 9
    (_S.SWITCHED_ON, _C.DISABLE_VOLTAGE): _S.SWITCH_ON_DISABLED,  # 10
    (_S.SWITCHED_ON, _C.QUICK_STOP): _S.SWITCH_ON_DISABLED,  # 10
    (_S.OPERATION_ENABLED, _C.QUICK_STOP): _S.QUICK_STOP_ACTIVE,  # 11
    (_S.QUICK_STOP_ACTIVE, _C.DISABLE_VOLTAGE): _S.SWITCH_ON_DISABLED,  # 12
    (_S.QUICK_STOP_ACTIVE, _C.ENABLE_OPERATION): _S.OPERATION_ENABLED,  # 16
}


def next_state(state: Cia402State, command: Command) -> Cia402State:
    """The state after a command (transitions 2..12 and 16); unchanged if not allowed.

    Fault reset (15) needs the controlword history (a rising edge of bit 7), so it is
    handled by :meth:`PowerStateMachine.apply_controlword`, not here.
    """
    return TRANSITIONS.get((state, command), state)


@dataclass(frozen=True, slots=True)
class Statusword:
    """A decoded statusword: the power state and the informational bits."""

    state: Cia402State
    voltage_enabled: bool = False
    warning: bool = False
    remote: bool = False
    target_reached: bool = False
    internal_limit: bool = False
    follows_command: bool = False
    following_error: bool = False


#: (field of :class:`Statusword`, its statusword bit): the flags beside the state bits.
STATUSWORD_FLAGS: tuple[tuple[str, int], ...] = (
    ("voltage_enabled", SW_VOLTAGE_ENABLED),
    ("warning", SW_WARNING),
    ("remote", SW_REMOTE),
    ("target_reached", SW_TARGET_REACHED),
    ("internal_limit", SW_INTERNAL_LIMIT),
    ("follows_command", SW_FOLLOWS_COMMAND),
    ("following_error", SW_FOLLOWING_ERROR),
)


def encode_statusword(status: Statusword) -> int:
    """The 16-bit statusword for a state and its flags (bits 8, 14, 15 are zero)."""
    word = STATE_BITS[status.state]
    for name, bit in STATUSWORD_FLAGS:
        if getattr(status, name):
            word |= bit
    return word


def decode_statusword(statusword: int) -> Statusword:
    """Decode a statusword; raises ValueError if it is not 16-bit or matches no state."""
    if not 0 <= statusword <= 0xFFFF:
        raise ValueError(f"statusword must be in 0..0xFFFF, got {statusword!r}")
    state = state_from_statusword(statusword)
    if state is None:
        raise ValueError(f"statusword 0x{statusword:04X} encodes no CiA 402 state")
    return Statusword(state, **{name: bool(statusword & bit) for name, bit in STATUSWORD_FLAGS})


class PowerStateMachine:
    """The device side of CiA 402 device control: one drive's power state.

    Starts in NOT_READY_TO_SWITCH_ON (transition 0); :meth:`init_complete` performs the
    automatic transition 1 to SWITCH_ON_DISABLED. Controlwords are applied with
    :meth:`apply_controlword`, which remembers the previous word to detect the rising
    edge of the fault-reset bit. Internal events: :meth:`fault` (13, from any state),
    :meth:`fault_reaction_complete` (14), :meth:`quick_stop_complete` (12, automatic,
    quick-stop option code 2: "slow down, then SWITCH_ON_DISABLED").
    """

    __slots__ = ("_last_controlword", "state")

    def __init__(self) -> None:
        self.state = Cia402State.NOT_READY_TO_SWITCH_ON
        self._last_controlword = 0

    @property
    def last_controlword(self) -> int:
        """The last controlword applied (object 0x6040 as the drive holds it)."""
        return self._last_controlword

    def init_complete(self) -> None:
        """Transition 1: self-test and initialisation done."""
        if self.state is Cia402State.NOT_READY_TO_SWITCH_ON:
            self.state = Cia402State.SWITCH_ON_DISABLED

    def apply_controlword(self, controlword: int) -> Cia402State:
        """Apply a received controlword; returns the new state.

        In FAULT only a rising edge of bit 7 acts (transition 15); in FAULT_REACTION_ACTIVE
        and NOT_READY_TO_SWITCH_ON every command is ignored.
        """
        command = decode_controlword(controlword)
        previous, self._last_controlword = self._last_controlword, controlword
        if command is Command.FAULT_RESET:
            rising = not previous & CONTROLWORD_FAULT_RESET_BIT
            if rising and self.state is Cia402State.FAULT:
                self.state = Cia402State.SWITCH_ON_DISABLED  # 15
        else:
            self.state = next_state(self.state, command)
        return self.state

    def fault(self) -> None:
        """Transition 13: a fault occurred (from any state but the fault states)."""
        if self.state not in (Cia402State.FAULT_REACTION_ACTIVE, Cia402State.FAULT):
            self.state = Cia402State.FAULT_REACTION_ACTIVE

    def fault_reaction_complete(self) -> None:
        """Transition 14: the fault reaction (braking) is done."""
        if self.state is Cia402State.FAULT_REACTION_ACTIVE:
            self.state = Cia402State.FAULT

    def quick_stop_complete(self) -> None:
        """Transition 12 (automatic): the quick-stop ramp has stopped the joint."""
        if self.state is Cia402State.QUICK_STOP_ACTIVE:
            self.state = Cia402State.SWITCH_ON_DISABLED

    def reset(self) -> None:
        """Application reset (NMT reset node): back to NOT_READY_TO_SWITCH_ON (0)."""
        self.state = Cia402State.NOT_READY_TO_SWITCH_ON
        self._last_controlword = 0

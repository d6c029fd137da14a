"""Write the DBC that describes the drive bus (decoder/can/gesture_bridge.dbc).

Usage: ``python tools/make_dbc.py [--out PATH] [--check]``. ``--check`` writes nothing
and exits 1 if the file on disk differs from what this script generates.

The DBC has one message per frame per node id 1..32 (DBC has no id ranges): TPDO1_n,
RPDO1_n, EMCY_n, HEARTBEAT_n, SDO_RX_n and SDO_TX_n (the bring-up's requests and the
drive's responses: command byte, index, sub-index and 4 data bytes, as expedited
transfers carry them), plus NMT and SYNC. The PDO signals (start bit, length, sign) come
from the one PDO layout, :data:`decoder.can.frames.PDO_LAYOUTS`, the position scaling from
:mod:`decoder.can.frames` (1 count = 1e-6 rad, or 1e-6 m for prismatic joints) and the
statusword bits and controlword values from :mod:`decoder.can.cia402`. The statusword is
split into its CiA 402 bits (so a log shows ``SW_OperationEnabled``); the controlword,
whose values the master always sends whole, is one signal with a value table of the
commands.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterable
from pathlib import Path

from decoder.can import cia402, frames

DBC_PATH = frames.DBC_PATH
NODE_IDS = range(1, 33)
MASTER = "Master"

#: (bit, signal name, meaning) of the CiA 402 statusword (the bits of
#: :mod:`decoder.can.cia402`); bits 8, 14, 15 are manufacturer specific and left out.
STATUSWORD_BITS = tuple(
    (mask.bit_length() - 1, name, meaning)
    for mask, name, meaning in (
        (cia402.SW_READY_TO_SWITCH_ON, "SW_ReadyToSwitchOn", "ready to switch on"),
        (cia402.SW_SWITCHED_ON, "SW_SwitchedOn", "switched on"),
        (cia402.SW_OPERATION_ENABLED, "SW_OperationEnabled", "operation enabled"),
        (cia402.SW_FAULT, "SW_Fault", "fault"),
        (cia402.SW_VOLTAGE_ENABLED, "SW_VoltageEnabled", "voltage enabled"),
        (cia402.SW_QUICK_STOP, "SW_QuickStop", "quick stop (0 = quick stop active)"),
        (cia402.SW_SWITCH_ON_DISABLED, "SW_SwitchOnDisabled", "switch on disabled"),
        (cia402.SW_WARNING, "SW_Warning", "warning"),
        (cia402.SW_REMOTE, "SW_Remote", "remote: controlword is processed"),
        (cia402.SW_TARGET_REACHED, "SW_TargetReached", "target reached"),
        (cia402.SW_INTERNAL_LIMIT, "SW_InternalLimitActive", "internal limit active"),
        (cia402.SW_FOLLOWS_COMMAND, "SW_FollowsCommand", "CSP: drive follows the command value"),
        (cia402.SW_FOLLOWING_ERROR, "SW_FollowingError", "CSP: following error"),
    )
)

CONTROLWORD_VALUES = (
    (cia402.CW_DISABLE_VOLTAGE, "DisableVoltage"),
    (cia402.CW_QUICK_STOP, "QuickStop"),
    (cia402.CW_SHUTDOWN, "Shutdown"),
    (cia402.CW_SWITCH_ON, "SwitchOn_DisableOperation"),
    (cia402.CW_ENABLE_OPERATION, "EnableOperation"),
    (cia402.CW_FAULT_RESET, "FaultReset"),
)

STATUSWORD = 0x6041
"""The object whose PDO signal is split into :data:`STATUSWORD_BITS`."""
CONTROLWORD = 0x6040
"""The object whose PDO signal gets :data:`CONTROLWORD_VALUES`."""
#: DBC signal name of each object the PDO layouts map (:data:`decoder.can.frames.PDO_LAYOUTS`;
#: the statusword's bits are signals of their own) and what the message comment says of it.
PDO_SIGNALS = {
    CONTROLWORD: ("Controlword", " (applied on receipt)"),
    0x607A: ("TargetPosition", " (taken at the next SYNC, cyclic synchronous position)"),
    0x6064: ("PositionActual", ""),
}
POSITION_OBJECTS = frozenset({0x607A, 0x6064})
"""Objects in counts of :data:`decoder.can.frames.POSITION_UNIT`: scaled to rad or m."""
NMT_COMMAND_VALUES = tuple((int(c), c.name) for c in frames.NmtCommand)
NMT_STATE_VALUES = tuple((int(s), s.name) for s in frames.NmtState)
EMCY_CODE_VALUES = (
    (frames.EMCY_NO_ERROR, "NoError_ErrorReset"),
    (0x1000, "GenericError"),
    (0x8130, "LifeGuardOrHeartbeatError"),
    (frames.EMCY_PARAMETER_ERROR, "ParameterError"),
    (frames.EMCY_FOLLOWING_ERROR, "FollowingError"),
)



def _drive(node: int) -> str:
    return f"Drive{node}"


def _signal(
    name: str,
    start: int,
    length: int,
    signed: bool,
    factor: str,
    lo: str,
    hi: str,
    unit: str,
    receivers: str,
) -> str:
    sign = "-" if signed else "+"
    return f' SG_ {name} : {start}|{length}@1{sign} ({factor},0) [{lo}|{hi}] "{unit}" {receivers}'


def _values(cob: int, signal: str, values: Iterable[tuple[int, str]]) -> str:
    table = " ".join(f'{value} "{name}"' for value, name in values)
    return f"VAL_ {cob} {signal} {table} ;"


def _pdo_signals(
    layout: frames.PdoLayout, cob: int, receivers: str, comments: list[str], values: list[str]
) -> list[str]:
    """The signals of one PDO, from its layout; their comments and value tables appended."""
    signals: list[str] = []
    for obj, start in zip(layout.objects, layout.offsets, strict=True):
        if obj.index == STATUSWORD:
            signals += [
                _signal(name, start + bit, 1, False, "1", "0", "1", "", receivers)
                for bit, name, _ in STATUSWORD_BITS
            ]
            comments += [
                f'CM_ SG_ {cob} {name} "Statusword bit {bit}: {meaning}.";'
                for bit, name, meaning in STATUSWORD_BITS
            ]
            continue
        name = PDO_SIGNALS[obj.index][0]
        lo = -(2 ** (obj.bits - 1)) if obj.signed else 0
        hi = 2 ** (obj.bits - 1) - 1 if obj.signed else 2**obj.bits - 1
        if obj.index in POSITION_OBJECTS:
            unit = frames.POSITION_UNIT
            signals.append(_signal(name, start, obj.bits, obj.signed, f"{unit:g}",
                                   f"{lo * unit:.6f}", f"{hi * unit:.6f}", "rad|m", receivers))
            comments.append(
                f'CM_ SG_ {cob} {name} "1 count = 1e-6 rad (revolute) or 1e-6 m (prismatic).";'
            )
        else:
            signals.append(_signal(name, start, obj.bits, obj.signed, "1", str(lo), str(hi), "",
                                   receivers))
        if obj.index == CONTROLWORD:
            values.append(_values(cob, name, CONTROLWORD_VALUES))
    return signals


def _pdo_objects(layout: frames.PdoLayout) -> str:
    """The mapped objects as a message comment names them."""
    return " and ".join(
        f"{o.name} 0x{o.index:04X}{PDO_SIGNALS.get(o.index, ('', ''))[1]}" for o in layout.objects
    )


def render_dbc(node_ids: Iterable[int] = NODE_IDS) -> str:
    """The DBC text for these node ids (deterministic, CRLF-free)."""
    nodes = [frames.check_node_id(n, "DBC node id") for n in node_ids]
    drives = ",".join(_drive(n) for n in nodes)
    messages: list[str] = []
    comments: list[str] = []
    values: list[str] = []

    messages.append(
        "\n".join(
            [
                f"BO_ {frames.COB_NMT} NMT: 2 {MASTER}",
                _signal("Command", 0, 8, False, "1", "0", "255", "", drives),
                _signal("NodeId", 8, 8, False, "1", "0", "127", "", drives),
            ]
        )
    )
    comments.append(f'CM_ BO_ {frames.COB_NMT} "NMT node control (CiA 301); NodeId 0 = all.";')
    values.append(_values(frames.COB_NMT, "Command", NMT_COMMAND_VALUES))
    messages.append(f"BO_ {frames.COB_SYNC} SYNC: 0 {MASTER}")
    comments.append(
        f'CM_ BO_ {frames.COB_SYNC} "SYNC, once per servo tick: drives take their latched '
        'targets and answer with TPDO1.";'
    )

    for n in nodes:
        drive = _drive(n)
        tpdo_layout, rpdo_layout = frames.TPDO1_LAYOUT, frames.RPDO1_LAYOUT
        tpdo, rpdo = tpdo_layout.cob_base + n, rpdo_layout.cob_base + n
        emcy, heartbeat = frames.COB_EMCY + n, frames.COB_HEARTBEAT + n

        comments.append(
            f'CM_ BO_ {tpdo} "{tpdo_layout.name} of node {n}: {_pdo_objects(tpdo_layout)}; '
            'sent on SYNC and on every statusword change.";'
        )
        signals = _pdo_signals(tpdo_layout, tpdo, MASTER, comments, values)
        messages.append(
            "\n".join([f"BO_ {tpdo} {tpdo_layout.name}_{n}: {frames.PDO1_DLC} {drive}", *signals])
        )

        comments.append(
            f'CM_ BO_ {rpdo} "{rpdo_layout.name} to node {n}: {_pdo_objects(rpdo_layout)}.";'
        )
        signals = _pdo_signals(rpdo_layout, rpdo, drive, comments, values)
        messages.append(
            "\n".join([f"BO_ {rpdo} {rpdo_layout.name}_{n}: {frames.PDO1_DLC} {MASTER}", *signals])
        )

        messages.append(
            "\n".join(
                [
                    f"BO_ {emcy} EMCY_{n}: {frames.EMCY_DLC} {drive}",
                    _signal("ErrorCode", 0, 16, False, "1", "0", "65535", "", MASTER),
                    _signal("ErrorRegister", 16, 8, False, "1", "0", "255", "", MASTER),
                    _signal(
                        "ManufacturerError",
                        24,
                        40,
                        False,
                        "1",
                        "0",
                        "1099511627775",
                        "",
                        MASTER,
                    ),
                ]
            )
        )
        comments.append(f'CM_ BO_ {emcy} "Emergency of node {n} (CiA 301).";')
        values.append(_values(emcy, "ErrorCode", EMCY_CODE_VALUES))

        messages.append(
            "\n".join(
                [
                    f"BO_ {heartbeat} HEARTBEAT_{n}: 1 {drive}",
                    _signal("NmtState", 0, 7, False, "1", "0", "127", "", MASTER),
                ]
            )
        )
        comments.append(f'CM_ BO_ {heartbeat} "Heartbeat of node {n}; NmtState 0 is the boot-up.";')
        values.append(_values(heartbeat, "NmtState", NMT_STATE_VALUES))

        for cob, name, sender, receiver, what in (
            (frames.COB_SDO_RX + n, f"SDO_RX_{n}", MASTER, drive, "SDO request to"),
            (frames.COB_SDO_TX + n, f"SDO_TX_{n}", drive, MASTER, "SDO response of"),
        ):
            messages.append(
                "\n".join(
                    [
                        f"BO_ {cob} {name}: 8 {sender}",
                        _signal("Command", 0, 8, False, "1", "0", "255", "", receiver),
                        _signal("Index", 8, 16, False, "1", "0", "65535", "", receiver),
                        _signal("SubIndex", 24, 8, False, "1", "0", "255", "", receiver),
                        _signal("Data", 32, 32, False, "1", "0", "4294967295", "", receiver),
                    ]
                )
            )
            comments.append(
                f'CM_ BO_ {cob} "{what} node {n} (CiA 301; expedited: Data holds the value, '
                'an abort its code).";'
            )

    header = "\n".join(
        [
            'VERSION ""',
            "",
            "NS_ :",
            "\tCM_",
            "\tBA_DEF_",
            "\tBA_",
            "\tVAL_",
            "",
            "BS_:",
            "",
            "BU_: " + " ".join([MASTER, *(_drive(n) for n in nodes)]),
        ]
    )
    comments.insert(
        0,
        'CM_ "gesture-bridge drive bus: CANopen CiA 301 and CiA 402 (cyclic synchronous '
        'position); generated by tools/make_dbc.py, do not edit.";',
    )
    attributes = 'BA_DEF_ "BusType" STRING ;\nBA_DEF_DEF_ "BusType" "CAN";\nBA_ "BusType" "CAN";'
    sections = [header, "\n\n".join(messages), "\n".join(comments), attributes, "\n".join(values)]
    return "\n\n".join(sections) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DBC_PATH, help="where to write the DBC")
    parser.add_argument(
        "--check", action="store_true", help="exit 1 if the file differs from the output"
    )
    args = parser.parse_args(argv)
    text = render_dbc()
    if args.check:
        current = args.out.read_text() if args.out.exists() else ""
        if current != text:
            print(f"{args.out} is out of date: run python tools/make_dbc.py", file=sys.stderr)
            return 1
        return 0
    args.out.write_text(text)
    print(f"wrote {args.out} ({len(text)} bytes, node ids 1..32)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

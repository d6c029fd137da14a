"""Write the DBC that describes the drive bus (decoder/can/gesture_bridge.dbc).

Usage: ``python tools/make_dbc.py [--out PATH] [--check]``. ``--check`` writes nothing
and exits 1 if the file on disk differs from what this script generates.

The DBC has one message per frame per node id 1..32 (DBC has no id ranges): TPDO1_n,
RPDO1_n, EMCY_n, HEARTBEAT_n, SDO_RX_n and SDO_TX_n (the bring-up's requests and the
drive's responses: command byte, index, sub-index and 4 data bytes, as expedited
transfers carry them), plus NMT and SYNC, with the layouts and the position
scaling of :mod:`decoder.can.frames` (1 count = 1e-6 rad, or 1e-6 m for prismatic
joints). The statusword is split into its CiA 402 bits (so a log shows
``SW_OperationEnabled``); the controlword, whose values the master always sends whole,
is one signal with a value table of the commands.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterable
from pathlib import Path

from decoder.can import frames

DBC_PATH = frames.DBC_PATH
NODE_IDS = range(1, 33)
MASTER = "Master"

#: (bit, signal name, meaning) of the CiA 402 statusword; bits 8, 14, 15 are
#: manufacturer specific and left out.
STATUSWORD_BITS = (
    (0, "SW_ReadyToSwitchOn", "ready to switch on"),
    (1, "SW_SwitchedOn", "switched on"),
    (2, "SW_OperationEnabled", "operation enabled"),
    (3, "SW_Fault", "fault"),
    (4, "SW_VoltageEnabled", "voltage enabled"),
    (5, "SW_QuickStop", "quick stop (0 = quick stop active)"),
    (6, "SW_SwitchOnDisabled", "switch on disabled"),
    (7, "SW_Warning", "warning"),
    (9, "SW_Remote", "remote: controlword is processed"),
    (10, "SW_TargetReached", "target reached"),
    (11, "SW_InternalLimitActive", "internal limit active"),
    (12, "SW_FollowsCommand", "CSP: drive follows the command value"),
    (13, "SW_FollowingError", "CSP: following error"),
)

CONTROLWORD_VALUES = (
    (0x00, "DisableVoltage"),
    (0x02, "QuickStop"),
    (0x06, "Shutdown"),
    (0x07, "SwitchOn_DisableOperation"),
    (0x0F, "EnableOperation"),
    (0x80, "FaultReset"),
)
NMT_COMMAND_VALUES = tuple((int(c), c.name) for c in frames.NmtCommand)
NMT_STATE_VALUES = tuple((int(s), s.name) for s in frames.NmtState)
EMCY_CODE_VALUES = (
    (frames.EMCY_NO_ERROR, "NoError_ErrorReset"),
    (0x1000, "GenericError"),
    (0x8130, "LifeGuardOrHeartbeatError"),
    (frames.EMCY_PARAMETER_ERROR, "ParameterError"),
    (frames.EMCY_FOLLOWING_ERROR, "FollowingError"),
)

POSITION_RANGE = (
    f"[{frames.I32_MIN * frames.POSITION_UNIT:.6f}|{frames.I32_MAX * frames.POSITION_UNIT:.6f}]"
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


def render_dbc(node_ids: Iterable[int] = NODE_IDS) -> str:
    """The DBC text for these node ids (deterministic, CRLF-free)."""
    nodes = [frames.check_node_id(n, "DBC node id") for n in node_ids]
    drives = ",".join(_drive(n) for n in nodes)
    lo_pos, hi_pos = POSITION_RANGE[1:-1].split("|")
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
        tpdo, rpdo = frames.COB_TPDO1 + n, frames.COB_RPDO1 + n
        emcy, heartbeat = frames.COB_EMCY + n, frames.COB_HEARTBEAT + n

        lines = [f"BO_ {tpdo} TPDO1_{n}: {frames.PDO1_DLC} {drive}"]
        lines += [
            _signal(name, bit, 1, False, "1", "0", "1", "", MASTER)
            for bit, name, _ in STATUSWORD_BITS
        ]
        lines.append(
            _signal("PositionActual", 16, 32, True, "1e-06", lo_pos, hi_pos, "rad|m", MASTER)
        )
        messages.append("\n".join(lines))
        comments.append(
            f'CM_ BO_ {tpdo} "TPDO1 of node {n}: statusword 0x6041 and position actual '
            'value 0x6064; sent on SYNC and on every statusword change.";'
        )
        comments += [
            f'CM_ SG_ {tpdo} {name} "Statusword bit {bit}: {meaning}.";'
            for bit, name, meaning in STATUSWORD_BITS
        ]
        comments.append(
            f'CM_ SG_ {tpdo} PositionActual "1 count = 1e-6 rad (revolute) or 1e-6 m (prismatic).";'
        )

        messages.append(
            "\n".join(
                [
                    f"BO_ {rpdo} RPDO1_{n}: {frames.PDO1_DLC} {MASTER}",
                    _signal("Controlword", 0, 16, False, "1", "0", "65535", "", drive),
                    _signal(
                        "TargetPosition", 16, 32, True, "1e-06", lo_pos, hi_pos, "rad|m", drive
                    ),
                ]
            )
        )
        comments.append(
            f'CM_ BO_ {rpdo} "RPDO1 to node {n}: controlword 0x6040 (applied on receipt) and '
            'target position 0x607A (taken at the next SYNC, cyclic synchronous position).";'
        )
        comments.append(
            f'CM_ SG_ {rpdo} TargetPosition "1 count = 1e-6 rad (revolute) or 1e-6 m (prismatic).";'
        )
        values.append(_values(rpdo, "Controlword", CONTROLWORD_VALUES))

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

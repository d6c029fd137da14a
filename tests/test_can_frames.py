"""CANopen frames of the drive bus: layouts, COB-IDs, errors, and the shipped DBC."""

from __future__ import annotations

import copy
import importlib.util
import math
from pathlib import Path

import can
import cantools
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from decoder.can import frames
from decoder.can.frames import (
    CanFrameError,
    CanFrameKind,
    Emcy,
    Heartbeat,
    Nmt,
    NmtCommand,
    NmtState,
    Rpdo1,
    Sync,
    Tpdo1,
)

ROOT = Path(__file__).resolve().parents[1]
DBC = ROOT / "decoder" / "can" / "gesture_bridge.dbc"

node_ids = st.integers(1, 127)
words = st.integers(0, 0xFFFF)
counts = st.integers(frames.I32_MIN, frames.I32_MAX)
any_frame = st.one_of(
    st.builds(Tpdo1, node_ids, words, counts),
    st.builds(Rpdo1, node_ids, words, counts),
    st.builds(Heartbeat, node_ids, st.sampled_from(list(NmtState))),
    st.builds(Emcy, node_ids, words, st.integers(0, 255), st.binary(min_size=5, max_size=5)),
    st.builds(Nmt, st.sampled_from(list(NmtCommand)), st.integers(0, 127)),
    st.builds(Sync, st.none() | st.integers(1, 240)),
)


def message(arbitration_id: int, data: bytes, **kwargs: object) -> can.Message:
    return can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=False, **kwargs)


def load_make_dbc():  # tools/ is not a package
    spec = importlib.util.spec_from_file_location("make_dbc", ROOT / "tools" / "make_dbc.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@given(any_frame)
def test_every_frame_round_trips_through_a_can_message(frame: frames.CanFrame) -> None:
    encoded = frames.encode(frame)
    assert not encoded.is_extended_id
    assert frames.decode(encoded) == frame


def test_pdo_layout_is_little_endian_word_then_signed_position() -> None:
    m = frames.encode_tpdo1(5, 0x1637, -1)
    assert m.arbitration_id == 0x185
    assert bytes(m.data) == bytes([0x37, 0x16, 0xFF, 0xFF, 0xFF, 0xFF])
    m = frames.encode_rpdo1(127, 0x000F, 1_570_796)  # pi/2 rad
    assert m.arbitration_id == 0x27F
    assert bytes(m.data) == bytes([0x0F, 0x00]) + (1_570_796).to_bytes(4, "little")


def test_pdo_payload_decoders_and_the_dbc_path() -> None:
    assert frames.decode_tpdo1(bytes([0x40, 0x02, 0xFE, 0xFF, 0xFF, 0xFF])) == (0x0240, -2)
    assert frames.decode_rpdo1(frames.encode_rpdo1(1, 0x0F, 7).data) == (0x0F, 7)
    with pytest.raises(CanFrameError, match="TPDO1: expected 6 data bytes, got 2"):
        frames.decode_tpdo1(b"\x00\x00")
    assert frames.DBC_PATH == DBC


def test_cob_ids_follow_the_predefined_connection_set() -> None:
    assert frames.encode_nmt(NmtCommand.START, 3).arbitration_id == 0x000
    assert bytes(frames.encode_nmt(NmtCommand.START, 3).data) == b"\x01\x03"
    assert bytes(frames.encode_nmt(NmtCommand.RESET_NODE).data) == b"\x81\x00"
    assert frames.encode_sync().arbitration_id == 0x080
    assert frames.encode_sync().dlc == 0
    assert bytes(frames.encode_sync(7).data) == b"\x07"
    assert frames.encode_emcy(9, 0x8611, 0x21).arbitration_id == 0x089
    assert bytes(frames.encode_emcy(9, 0x8611, 0x21).data) == b"\x11\x86\x21\x00\x00\x00\x00\x00"
    assert frames.encode_heartbeat(4, NmtState.OPERATIONAL).arbitration_id == 0x704
    assert bytes(frames.encode_heartbeat(4, NmtState.BOOT_UP).data) == b"\x00"


def test_classify_covers_every_11_bit_id() -> None:
    expected_functions = {
        0x080: CanFrameKind.EMCY,
        0x180: CanFrameKind.TPDO1,
        0x200: CanFrameKind.RPDO1,
        0x700: CanFrameKind.HEARTBEAT,
    }
    for cob in range(0x800):
        got = frames.classify(cob)
        if cob == 0x000:
            assert got == (CanFrameKind.NMT, 0)
        elif cob == 0x080:
            assert got == (CanFrameKind.SYNC, 0)
        elif cob & 0x780 in expected_functions and cob & 0x7F:
            assert got == (expected_functions[cob & 0x780], cob & 0x7F)
        else:
            assert got is None, hex(cob)  # SDO, TPDO2.., node 0 of a node function
    assert frames.classify(0x800) is None
    assert frames.classify(-1) is None


def test_foreign_frames_decode_to_none() -> None:
    assert frames.decode(message(0x581, b"\x43\x00\x10\x00\x00\x00\x00\x00")) is None  # SDO
    assert frames.decode(can.Message(arbitration_id=0x181, data=b"123456")) is None  # 29-bit
    assert frames.decode(can.Message(is_error_frame=True)) is None


@pytest.mark.parametrize(
    ("cob", "data", "complaint"),
    [
        (0x181, b"\x00" * 5, "0x181 (TPDO1): expected 6 data bytes, got 5"),
        (0x201, b"\x00" * 7, "0x201 (RPDO1): expected 6 data bytes, got 7"),
        (0x701, b"", "0x701 (HEARTBEAT): expected 1 data byte, got 0"),
        (0x701, b"\x03", "unknown NMT state 0x03"),
        (0x081, b"\x00" * 7, "0x081 (EMCY): expected 8 data bytes"),
        (0x000, b"\x01", "0x000 (NMT): expected 2 data bytes, got 1"),
        (0x000, b"\x05\x01", "unknown NMT command 0x05"),
        (0x000, b"\x01\x80", "NMT node id 128"),
        (0x080, b"\x00", "counter 1..240"),
        (0x080, b"\x01\x02", "counter 1..240"),
    ],
)
def test_malformed_payloads_are_rejected_naming_the_cob_id(
    cob: int, data: bytes, complaint: str
) -> None:
    with pytest.raises(CanFrameError, match=complaint.replace("(", r"\(").replace(")", r"\)")):
        frames.decode(message(cob, data))


def test_remote_frames_on_our_ids_are_rejected() -> None:
    with pytest.raises(CanFrameError, match="remote"):
        frames.decode(message(0x181, b"", is_remote_frame=True, dlc=6))


@pytest.mark.parametrize("bad", [0, 128, -3, 1.0, True, "1"])
def test_bad_node_ids_are_rejected(bad: object) -> None:
    with pytest.raises(CanFrameError, match="TPDO1 node id"):
        frames.encode_tpdo1(bad, 0, 0)  # type: ignore[arg-type]


def test_encoders_check_their_fields() -> None:
    with pytest.raises(CanFrameError, match="PDO word"):
        frames.encode_rpdo1(1, 0x10000, 0)
    with pytest.raises(CanFrameError, match="i32"):
        frames.encode_rpdo1(1, 0, 2**31)
    with pytest.raises(CanFrameError, match="error code"):
        frames.encode_emcy(1, 0x10000, 0)
    with pytest.raises(CanFrameError, match="error register"):
        frames.encode_emcy(1, 0, 256)
    with pytest.raises(CanFrameError, match="5 bytes"):
        frames.encode_emcy(1, 0, 0, b"\x00")
    with pytest.raises(CanFrameError, match="SYNC counter"):
        frames.encode_sync(241)
    with pytest.raises(CanFrameError, match="NMT node id"):
        frames.encode_nmt(NmtCommand.START, 200)


def test_position_scaling_is_one_micro_unit_per_count() -> None:
    assert frames.POSITION_UNIT == 1e-6
    assert frames.to_counts(math.pi) == 3_141_593
    assert frames.to_counts(-0.0000004) == 0
    assert frames.to_counts(-0.0000006) == -1
    assert frames.to_si(3_141_593) == pytest.approx(math.pi, abs=1e-6)
    assert frames.to_counts(2147.483647) == frames.I32_MAX
    for bad in (2147.5, -2147.5, math.nan, math.inf):
        with pytest.raises(CanFrameError, match="position"):
            frames.to_counts(bad)


@given(st.floats(-2147.0, 2147.0))
def test_counts_round_trip_within_half_a_count(x: float) -> None:
    assert abs(frames.to_si(frames.to_counts(x)) - x) <= 0.5e-6 + 1e-12


def test_bus_message_deep_copy_is_an_independent_equal_message() -> None:
    original = frames.encode_tpdo1(3, 0x0637, 42)
    original.timestamp = 12.5
    duplicate = copy.deepcopy(original)
    assert type(duplicate) is can.Message
    assert duplicate.equals(original, timestamp_delta=None)
    assert duplicate.timestamp == 12.5
    duplicate.data[0] = 0
    assert original.data[0] == 0x37


def test_shipped_dbc_is_what_the_generator_writes() -> None:
    assert DBC.read_text() == load_make_dbc().render_dbc(), "run python tools/make_dbc.py"


def test_dbc_loads_and_has_every_frame_for_nodes_1_to_32() -> None:
    db = cantools.database.load_file(DBC)
    ids = {m.frame_id for m in db.messages}
    expected = {0x000, 0x080}
    for n in range(1, 33):
        expected |= {0x080 + n, 0x180 + n, 0x200 + n, 0x700 + n, 0x580 + n, 0x600 + n}
    assert ids == expected
    assert db.get_message_by_frame_id(0x181).length == 6
    assert db.get_message_by_frame_id(0x201).length == 6
    assert db.get_message_by_frame_id(0x081).length == 8


@settings(deadline=None)  # the first example loads the DBC (~0.5 s on a loaded machine)
@given(st.integers(1, 32), words, counts)
def test_dbc_decodes_pdos_as_the_frames_module_encodes_them(
    node: int, word: int, position: int
) -> None:
    db = _db()
    tpdo = frames.encode_tpdo1(node, word, position)
    decoded = db.decode_message(tpdo.arbitration_id, bytes(tpdo.data), decode_choices=False)
    assert decoded["PositionActual"] == pytest.approx(position * 1e-6, abs=1e-9)
    bits = {0: "ReadyToSwitchOn", 2: "OperationEnabled", 3: "Fault", 6: "SwitchOnDisabled"}
    bits |= {10: "TargetReached", 13: "FollowingError"}
    for bit, name in bits.items():
        assert decoded[f"SW_{name}"] == (word >> bit) & 1
    rpdo = frames.encode_rpdo1(node, word, position)
    decoded = db.decode_message(rpdo.arbitration_id, bytes(rpdo.data), decode_choices=False)
    assert decoded == {
        "Controlword": word,
        "TargetPosition": pytest.approx(position * 1e-6, abs=1e-9),
    }


def test_dbc_names_commands_states_and_error_codes() -> None:
    db = _db()
    assert str(db.decode_message(0x203, b"\x00\x00\x00\x00\x00\x00")["Controlword"]) == (
        "DisableVoltage"
    )
    assert str(db.decode_message(0x203, b"\x0f\x00\x00\x00\x00\x00")["Controlword"]) == (
        "EnableOperation"
    )
    assert str(db.decode_message(0x707, b"\x05")["NmtState"]) == "OPERATIONAL"
    assert str(db.decode_message(0x707, b"\x00")["NmtState"]) == "BOOT_UP"
    emcy = frames.encode_emcy(2, frames.EMCY_FOLLOWING_ERROR, 0x21)
    decoded = db.decode_message(emcy.arbitration_id, bytes(emcy.data))
    assert str(decoded["ErrorCode"]) == "FollowingError"
    assert decoded["ErrorRegister"] == 0x21
    nmt = frames.encode_nmt(NmtCommand.START, 0)
    assert str(db.decode_message(0, bytes(nmt.data))["Command"]) == "START"
    assert db.decode_message(0x080, b"") == {}


_DB: list[cantools.database.Database] = []


def _db() -> cantools.database.Database:
    if not _DB:
        _DB.append(cantools.database.load_file(DBC))
    return _DB[0]

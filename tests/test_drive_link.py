"""gblink (decoder.can.link): the drive bus between processes, over loopback TCP.

The records and the stream parser are pure; the rest runs a host and clients in this
process over real sockets (one host per test, closed at the end). Nothing is timed.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator

import can
import pytest

from decoder.can import link
from decoder.can.drive_sim import DriveParams, SimulatedDriveRack
from decoder.can.master import DriveBus
from decoder.drives import free_loopback_port

WAIT = 30.0


def test_records_round_trip_through_a_stream_cut_anywhere() -> None:
    msgs = [
        can.Message(arbitration_id=0x181, data=b"\x37\x12\x01\x02\x03\x04",
                    is_extended_id=False),
        can.Message(arbitration_id=0x080, data=b"", is_extended_id=False),
        can.Message(arbitration_id=0x1FFFF0A0, data=b"\xff" * 8, is_extended_id=True),
        can.Message(arbitration_id=0x701, is_remote_frame=True, dlc=1, is_extended_id=False),
        can.Message(arbitration_id=0x123, data=bytes(range(12)), is_fd=True,
                    bitrate_switch=True, is_extended_id=False),
    ]
    wire = b"".join(link.pack(m, 12.5) for m in msgs)
    for cut in range(len(wire) + 1):
        stream = link._Stream()
        records = stream.records(wire[:cut]) + stream.records(wire[cut:])
        got = [link._message(*r[:5]) for r in records]
        assert len(got) == len(msgs), cut
        for a, b in zip(got, msgs, strict=True):
            assert a.equals(b, timestamp_delta=None), (cut, a, b)
            assert a.timestamp == 12.5


@pytest.mark.parametrize("channel", ["0.0.0.0:5000", "192.168.1.2:5000", "localhost:5000",
                                     "127.0.0.1", "127.0.0.1:0", "127.0.0.1:x"])
def test_only_a_loopback_address_with_a_port_is_a_channel(channel: str) -> None:
    with pytest.raises(ValueError, match="gblink channel"):
        link.parse_channel(channel)


@pytest.fixture
def host() -> Iterator[tuple[link.LinkHostBus, threading.Thread, list[can.Message]]]:
    """A host whose receive loop runs on a thread (as the rack's Notifier runs it)."""
    bus = link.LinkHostBus(link.channel_for(free_loopback_port()))
    got: list[can.Message] = []
    stop = threading.Event()

    def pump() -> None:
        while not stop.is_set():
            msg = bus.recv(0.05)
            if msg is not None:
                got.append(msg)

    thread = threading.Thread(target=pump, daemon=True)
    thread.start()
    yield bus, thread, got
    stop.set()
    thread.join(5.0)
    bus.shutdown()


def until(predicate, timeout: float = WAIT) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.005)
    return predicate()


@pytest.mark.e2e
def test_a_frame_reaches_the_host_and_every_other_client_never_its_sender(host) -> None:
    bus, _, got = host
    a = link.LinkBus(bus.channel)
    b = link.LinkBus(bus.channel)
    sync_only = link.LinkBus(bus.channel, can_filters=[{"can_id": 0x080, "can_mask": 0x7FF,
                                                        "extended": False}])
    try:
        assert until(lambda: bus.clients == 3)
        before = time.time()
        a.send_many([can.Message(arbitration_id=0x201, data=b"\x0f\x00\x01\x00\x00\x00",
                                 is_extended_id=False),
                     can.Message(arbitration_id=0x080, data=b"", is_extended_id=False)])
        assert until(lambda: len(got) == 2)
        assert [m.arbitration_id for m in got] == [0x201, 0x080]
        assert all(m.timestamp >= before for m in got)  # stamped where they reach the host
        assert [b.recv(WAIT).arbitration_id for _ in range(2)] == [0x201, 0x080]
        assert sync_only.recv(WAIT).arbitration_id == 0x080  # filtered by the host
        assert a.recv(0.2) is None  # never back to its sender
        assert sync_only.recv(0.2) is None
        bus.send(can.Message(arbitration_id=0x181, data=b"\x37\x02\x00\x00\x00\x00",
                             is_extended_id=False))
        assert a.recv(WAIT).arbitration_id == 0x181
        assert b.recv(WAIT).arbitration_id == 0x181
        assert sync_only.recv(0.2) is None
    finally:
        for c in (a, b, sync_only):
            c.shutdown()


@pytest.mark.e2e
def test_a_client_whose_host_went_away_fails_loudly(host) -> None:
    bus, _, _ = host
    client = link.LinkBus(bus.channel)
    assert until(lambda: bus.clients == 1)
    bus.shutdown()
    with pytest.raises(can.CanOperationError, match="drive bus"):
        for _ in range(100):
            client.recv(0.1)
    with pytest.raises(OSError):
        for _ in range(100):  # the kernel may take the first writes after the close
            client.send(can.Message(arbitration_id=0x80, data=b"", is_extended_id=False))
            time.sleep(0.01)
    client.shutdown()


@pytest.mark.e2e
def test_a_port_that_is_not_a_gblink_host_is_a_clear_error() -> None:
    with socket.socket() as other:
        other.bind(("127.0.0.1", 0))
        other.listen()
        channel = link.channel_for(other.getsockname()[1])

        def answer() -> None:
            conn, _ = other.accept()
            conn.recv(1024)
            conn.sendall(b"HTTP/1.1 400 Bad Request\r\n\r\n")
            conn.close()

        threading.Thread(target=answer, daemon=True).start()
        with pytest.raises(can.CanInitializationError, match="not a gblink drive bus"):
            link.LinkBus(channel)
    with pytest.raises(can.CanInitializationError, match="cannot connect"):
        link.LinkBus(link.channel_for(free_loopback_port()))


@pytest.mark.e2e
def test_master_and_rack_over_gblink_enable_move_and_stop() -> None:
    channel = link.channel_for(free_loopback_port())
    rack = SimulatedDriveRack([DriveParams(n, f"j{n}", 0.1 * n) for n in (1, 2, 3)],
                              interface="gblink", channel=channel, serve=True).start()
    try:
        with DriveBus([1, 2, 3], interface="gblink", channel=channel) as m:
            m.enable(timeout=WAIT)
            assert m.all_enabled()
            target = m.actual_positions() + 0.001

            def cycle() -> bool:  # one servo cycle; the drives move only on SYNC, by the
                m.write_setpoints(target)  # time since the last one (50 back-to-back
                m.sync()                   # SYNCs on an idle host can span less than
                assert m.wait_feedback(WAIT)  # their 10 ms lag: keep cycling until there)
                return abs(m.actual_positions() - target).max() < 1e-4

            assert until(cycle)
            m.disable_all()
            assert m.wait_all_disabled(WAIT)
    finally:
        rack.close()


@pytest.mark.e2e
def test_can_scan_finds_the_drives_over_gblink() -> None:
    from decoder.can.scan import scan

    channel = link.channel_for(free_loopback_port())
    rack = SimulatedDriveRack([DriveParams(n, f"j{n}") for n in (3, 4)], interface="gblink",
                              channel=channel, serve=True).start()
    try:
        found = scan("gblink", channel, range(1, 8), sdo_timeout=WAIT / 10)
    finally:
        rack.close()
    assert [n.node_id for n in found] == [3, 4]
    assert all(n.identity is not None and n.nmt == "PRE_OPERATIONAL" for n in found), found


@pytest.mark.e2e
def test_frames_that_follow_the_hello_in_the_same_read_are_kept() -> None:
    """A host already sending (the drives answer SYNCs) may put records right behind its
    OK line; they are frames, not part of the answer."""
    record = link.pack(can.Message(arbitration_id=0x181, data=b"\x37\x02\x00\x00\x00\x00",
                                   is_extended_id=False), 1.0)
    with socket.socket() as other:
        other.bind(("127.0.0.1", 0))
        other.listen()

        def answer() -> None:
            conn, _ = other.accept()
            conn.recv(1024)
            conn.sendall(link.HELLO + b" OK\n" + record + record[:5])
            time.sleep(0.2)
            conn.sendall(record[5:])
            time.sleep(0.5)
            conn.close()

        threading.Thread(target=answer, daemon=True).start()
        client = link.LinkBus(link.channel_for(other.getsockname()[1]))
        try:
            assert [client.recv(WAIT).arbitration_id for _ in range(2)] == [0x181, 0x181]
        finally:
            client.shutdown()

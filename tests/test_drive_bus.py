"""Simulated drives and the drive-bus master, alone and over a real python-can virtual bus."""

from __future__ import annotations

import itertools
import math
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import can
import cantools
import numpy as np
import pytest

from decoder.can import frames
from decoder.can.cia402 import (
    CW_DISABLE_VOLTAGE,
    CW_ENABLE_OPERATION,
    CW_FAULT_RESET,
    CW_QUICK_STOP,
    CW_SHUTDOWN,
    CW_SWITCH_ON,
    Cia402State,
    Statusword,
    decode_statusword,
    encode_statusword,
    state_from_statusword,
)
from decoder.can.drive_sim import DriveParams, SimulatedDrive, SimulatedDriveRack
from decoder.can.frames import NmtState
from decoder.can.master import DriveBus, DriveError

pytestmark = pytest.mark.e2e  # a drive bus with a rack of simulated drives, threads and timing

S = Cia402State
DBC = Path(__file__).resolve().parents[1] / "decoder" / "can" / "gesture_bridge.dbc"
WAIT = 5.0  # generous: a loaded 2-core machine
_channels = itertools.count()


def enabled(drive: SimulatedDrive) -> SimulatedDrive:
    for word in (CW_SHUTDOWN, CW_SWITCH_ON, CW_ENABLE_OPERATION):
        drive.apply_controlword(word)
    assert drive.state is S.OPERATION_ENABLED
    return drive


def eventually(predicate, timeout: float = WAIT) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.005)
    return predicate()


class ManualClock:
    """Seconds that move only when the test says so."""

    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


class Tap:
    """An independent listener on the same bus, as candump would be."""

    def __init__(self, channel: str) -> None:
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.messages: list[can.Message] = []
        self.notifier = can.Notifier(self.bus, [self.messages.append], timeout=0.05)

    def frames(self) -> list[frames.CanFrame]:
        return [f for f in (frames.decode(m) for m in list(self.messages)) if f is not None]

    def close(self) -> None:
        self.notifier.stop()
        self.bus.shutdown()


@pytest.fixture
def channel() -> str:
    return f"test-drive-bus-{next(_channels)}-{time.monotonic_ns()}"


@pytest.fixture
def tap(channel: str) -> Iterator[Tap]:
    t = Tap(channel)
    yield t
    t.close()


NODES = [1, 2, 3]


def rack_params() -> list[DriveParams]:
    return [
        DriveParams(n, f"j{n}", 0.1 * n, velocity_limit=1.0, tau=0.02, following_error_window=0.2)
        for n in NODES
    ]


@pytest.fixture
def rack(channel: str) -> Iterator[SimulatedDriveRack]:
    with SimulatedDriveRack(rack_params(), channel=channel) as r:
        yield r


@pytest.fixture
def master(channel: str, rack: SimulatedDriveRack) -> Iterator[DriveBus]:
    with DriveBus(NODES, channel=channel) as m:
        yield m


# SimulatedDrive, pure -------------------------------------------------------------------


def test_drive_params_are_validated_with_the_field_named() -> None:
    with pytest.raises(frames.CanFrameError, match="drive 'knee': node_id"):
        DriveParams(0, "knee")
    with pytest.raises(ValueError, match="velocity_limit must be finite and > 0"):
        DriveParams(1, velocity_limit=0.0)
    with pytest.raises(ValueError, match="tau must be finite and >= 0"):
        DriveParams(1, tau=-0.1)
    with pytest.raises(ValueError, match="following_error_window"):
        DriveParams(1, following_error_window=math.nan)
    with pytest.raises(ValueError, match="initial_position"):
        DriveParams(1, initial_position=math.inf)
    DriveParams(1, tau=0.0)


def test_disabled_drive_holds_its_brake_whatever_the_target() -> None:
    drive = SimulatedDrive(DriveParams(1, initial_position=0.3))
    assert drive.state is S.SWITCH_ON_DISABLED
    for state_words in ([], [CW_SHUTDOWN], [CW_SWITCH_ON]):
        for word in state_words:
            drive.apply_controlword(word)
        drive.receive_rpdo(CW_SWITCH_ON if state_words else CW_DISABLE_VOLTAGE, 2.0)
        for _ in range(10):
            assert drive.step(0.01) is None
        assert drive.position == 0.3
    assert drive.state is S.SWITCHED_ON


def test_enabling_takes_the_current_position_and_ignores_the_enabling_target() -> None:
    drive = SimulatedDrive(DriveParams(1, initial_position=-0.5))
    drive.apply_controlword(CW_SHUTDOWN)
    drive.apply_controlword(CW_SWITCH_ON)
    drive.receive_rpdo(CW_ENABLE_OPERATION, 1.0)
    assert drive.state is S.OPERATION_ENABLED
    for _ in range(5):
        drive.step(0.01)
    assert drive.position == -0.5
    assert drive.demand == -0.5


def test_first_order_lag_below_the_velocity_limit() -> None:
    tau, dt, step = 0.05, 0.002, 0.01
    drive = enabled(SimulatedDrive(DriveParams(1, velocity_limit=10.0, tau=tau)))
    drive.receive_rpdo(CW_ENABLE_OPERATION, step)
    drive.step(dt)  # SYNC: the latched target becomes the demand
    assert drive.position == 0.0 and drive.demand == step
    for k in range(1, 51):
        drive.step(dt)
        assert drive.position == pytest.approx(step * (1 - math.exp(-k * dt / tau)), rel=1e-9)


def test_velocity_limit_caps_the_speed_and_the_lag_takes_over_near_the_target() -> None:
    drive = enabled(
        SimulatedDrive(DriveParams(1, velocity_limit=0.5, tau=0.01, following_error_window=1.0))
    )
    drive.receive_rpdo(CW_ENABLE_OPERATION, 0.6)
    drive.step(0.01)
    positions = []
    for _ in range(200):
        before = drive.position
        drive.step(0.01)
        assert drive.position - before <= 0.5 * 0.01 + 1e-12
        positions.append(drive.position)
    assert positions[10] == pytest.approx(11 * 0.005)  # rate limited, straight line
    assert drive.position == pytest.approx(0.6, abs=1e-6)
    assert decode_statusword(drive.statusword()).target_reached


def test_zero_tau_follows_the_demand_exactly_within_the_velocity_limit() -> None:
    drive = enabled(SimulatedDrive(DriveParams(1, velocity_limit=1.0, tau=0.0)))
    drive.receive_rpdo(CW_ENABLE_OPERATION, 0.004)
    drive.step(0.002)
    drive.step(0.002)
    assert drive.position == pytest.approx(0.002)
    drive.step(0.002)
    assert drive.position == pytest.approx(0.004)


def test_following_error_faults_the_drive_brakes_it_and_returns_emcy_8611() -> None:
    drive = enabled(SimulatedDrive(DriveParams(4, velocity_limit=1.0, following_error_window=0.05)))
    drive.receive_rpdo(CW_ENABLE_OPERATION, 0.5)
    assert drive.step(0.002) is None  # takes the target
    emcy = drive.step(0.002)
    assert emcy == frames.Emcy(4, 0x8611, 0x21)
    assert drive.state is S.FAULT
    status = decode_statusword(drive.statusword())
    assert status.following_error and not status.voltage_enabled
    held = drive.position
    drive.receive_rpdo(CW_ENABLE_OPERATION, 0.5)
    drive.step(0.002)
    assert drive.position == held
    assert drive.apply_controlword(CW_DISABLE_VOLTAGE) is None
    assert drive.apply_controlword(CW_FAULT_RESET) == frames.Emcy(4, 0x0000, 0)
    assert drive.state is S.SWITCH_ON_DISABLED
    assert not decode_statusword(drive.statusword()).following_error


def test_quick_stop_holds_then_switches_on_disabled() -> None:
    drive = enabled(SimulatedDrive(DriveParams(1, tau=0.0)))
    drive.receive_rpdo(CW_ENABLE_OPERATION, 0.01)
    drive.step(0.002)
    drive.step(0.002)
    drive.apply_controlword(CW_QUICK_STOP)
    assert drive.state is S.QUICK_STOP_ACTIVE
    where = drive.position
    drive.step(0.002)
    assert drive.state is S.SWITCH_ON_DISABLED
    assert drive.position == where


def test_communication_loss_and_reset() -> None:
    drive = enabled(SimulatedDrive(DriveParams(1, initial_position=0.2)))
    drive.communication_lost()
    assert drive.state is S.SWITCH_ON_DISABLED
    drive = enabled(SimulatedDrive(DriveParams(1, following_error_window=0.01)))
    drive.receive_rpdo(CW_ENABLE_OPERATION, 1.0)
    drive.step(0.01)
    drive.step(0.01)
    assert drive.state is S.FAULT
    drive.reset()
    assert drive.state is S.SWITCH_ON_DISABLED and drive.error_code == 0


def test_the_drive_statusword_is_encode_statusword_of_its_state_and_flags() -> None:
    # SimulatedDrive.statusword() computes the word inline (it runs for every frame); it
    # must stay what cia402.encode_statusword makes of the flags its docstring lists.
    drive = SimulatedDrive(DriveParams(1, velocity_limit=1.0, tau=0.0, following_error_window=0.05))
    seen: set[Cia402State] = set()

    def check() -> None:
        state = drive.state
        expected = Statusword(
            state,
            voltage_enabled=state not in (S.NOT_READY_TO_SWITCH_ON, S.SWITCH_ON_DISABLED, S.FAULT),
            remote=True,
            target_reached=abs(drive.demand - drive.position) <= drive.params.position_window,
            follows_command=state is S.OPERATION_ENABLED,
            following_error=drive.following_error,
        )
        assert drive.statusword() == encode_statusword(expected), state
        seen.add(state)

    check()
    for word in (CW_SHUTDOWN, CW_SWITCH_ON, CW_ENABLE_OPERATION):
        drive.apply_controlword(word)
        check()
    drive.receive_rpdo(CW_ENABLE_OPERATION, 0.5)
    drive.step(0.002)  # takes the target: not reached
    check()
    drive.step(0.002)  # following error: FAULT
    check()
    drive.apply_controlword(CW_FAULT_RESET)
    check()
    enabled(drive).apply_controlword(CW_QUICK_STOP)
    check()
    assert seen >= {S.SWITCH_ON_DISABLED, S.READY_TO_SWITCH_ON, S.SWITCHED_ON,
                    S.OPERATION_ENABLED, S.FAULT, S.QUICK_STOP_ACTIVE}


def test_negative_step_is_rejected() -> None:
    with pytest.raises(ValueError, match="drive 1: step dt must be >= 0"):
        SimulatedDrive(DriveParams(1)).step(-0.001)


def test_rack_and_master_reject_bad_configuration() -> None:
    with pytest.raises(ValueError, match="duplicate node ids \\[2\\]"):
        SimulatedDriveRack([DriveParams(2), DriveParams(2)])
    with pytest.raises(ValueError, match="at least one drive"):
        SimulatedDriveRack([])
    with pytest.raises(ValueError, match="duplicate node ids \\[5\\]"):
        DriveBus([5, 5])
    with pytest.raises(frames.CanFrameError, match=r"node_ids\[1\]"):
        DriveBus([5, 200])
    with pytest.raises(ValueError, match="at least one node"):
        DriveBus([])


# over the bus ---------------------------------------------------------------------------


def test_start_reports_every_drive_disabled_at_its_initial_position(
    master: DriveBus, rack: SimulatedDriveRack
) -> None:
    assert master.states() == [S.SWITCH_ON_DISABLED] * 3
    np.testing.assert_allclose(master.actual_positions(), [0.1, 0.2, 0.3], atol=1e-6)
    assert master.all_disabled() and not master.all_enabled()
    assert all(rack.nmt_state(n) is NmtState.OPERATIONAL for n in NODES)
    assert eventually(lambda: all(s is NmtState.OPERATIONAL for s in master.nmt_states().values()))
    assert master.faults() == {}
    with pytest.raises(DriveError, match="already started"):
        master.start()


def test_start_names_the_nodes_that_do_not_answer(channel: str) -> None:
    with SimulatedDriveRack([DriveParams(1)], channel=channel):
        bus = DriveBus([1, 7, 9], channel=channel)
        with pytest.raises(DriveError, match=r"no SDO answer from nodes \[7, 9\]"):
            bus.start(timeout=0.3)  # the SDO bring-up finds them missing first
        bus.bringup = None  # drives configured by other means: the TPDO1 wait names them
        with pytest.raises(DriveError, match=r"no TPDO1 from nodes \[7, 9\]"):
            bus.start(timeout=0.3)
        with pytest.raises(DriveError, match="not started"):
            bus.disable_all()
        with pytest.raises(DriveError, match="not started"):
            bus.write_setpoints(np.zeros(3))


def test_enable_brings_every_drive_to_operation_enabled(master: DriveBus) -> None:
    changes: list[tuple[int, S, S]] = []
    master.on_state_change = lambda node, old, new: changes.append((node, old, new))
    master.enable(timeout=WAIT)
    assert master.all_enabled()
    assert master.states() == [S.OPERATION_ENABLED] * 3
    for node in NODES:
        path = [(old, new) for n, old, new in changes if n == node]
        assert path == [
            (S.SWITCH_ON_DISABLED, S.READY_TO_SWITCH_ON),
            (S.READY_TO_SWITCH_ON, S.SWITCHED_ON),
            (S.SWITCHED_ON, S.OPERATION_ENABLED),
        ]
    master.enable(timeout=WAIT)  # already enabled: nothing to do
    assert master.all_enabled()


def test_drives_follow_setpoints_with_lag_and_velocity_limit(channel: str) -> None:
    clock = ManualClock()
    params = [
        DriveParams(1, initial_position=0.0, velocity_limit=0.5, tau=0.03),
        DriveParams(2, initial_position=1.0, velocity_limit=2.0, tau=0.0),
    ]
    models = [SimulatedDrive(p) for p in params]
    with (
        SimulatedDriveRack(params, channel=channel, clock=clock),
        DriveBus([1, 2], channel=channel) as master,
    ):
        master.enable(timeout=WAIT)
        for model in models:
            enabled(model)
        dt = 0.01
        start = master.actual_positions()
        for k in range(60):
            setpoints = start + np.array([0.002, -0.004]) * min(k, 40)
            clock.now += dt
            master.write_setpoints(setpoints)
            master.sync()
            assert master.wait_feedback(WAIT)
            for model, x in zip(models, setpoints, strict=True):
                model.receive_rpdo(CW_ENABLE_OPERATION, frames.to_si(frames.to_counts(x)))
                model.step(dt)
            expected = [frames.to_si(frames.to_counts(m.position)) for m in models]
            np.testing.assert_allclose(master.actual_positions(), expected, atol=1.5e-6)
        moved = master.actual_positions() - start
        # node 2 tracks exactly (no lag) one tick behind; node 1 lags by about v * tau
        assert moved[1] == pytest.approx(-0.16, abs=1e-5)
        assert 0.06 < moved[0] < 0.08
        assert master.all_enabled()


def test_disable_all_switches_every_drive_off_as_an_independent_listener_sees_it(
    master: DriveBus, tap: Tap, rack: SimulatedDriveRack
) -> None:
    master.enable(timeout=WAIT)
    master.disable_all()
    assert master.wait_all_disabled(WAIT)

    def reported_disabled() -> set[int]:
        return {
            f.node_id
            for f in tap.frames()
            if isinstance(f, frames.Tpdo1)
            and decode_statusword(f.statusword).state is S.SWITCH_ON_DISABLED
        }

    assert eventually(lambda: reported_disabled() == set(NODES))
    assert master.all_disabled() and master.states() == [S.SWITCH_ON_DISABLED] * 3
    # The servo thread keeps writing: every later frame carries disable voltage.
    tap.messages.clear()
    for k in range(5):  # new targets each tick: each is sent (unchanged ones are not)
        master.write_setpoints(master.actual_positions() + 0.01 * (k + 1))
        master.sync()
        assert master.wait_feedback(WAIT)
    assert eventually(lambda: sum(isinstance(f, frames.Rpdo1) for f in tap.frames()) >= 15)
    rpdos = [f for f in tap.frames() if isinstance(f, frames.Rpdo1)]
    assert all(f.controlword == CW_DISABLE_VOLTAGE for f in rpdos)
    assert master.states() == [S.SWITCH_ON_DISABLED] * 3
    np.testing.assert_allclose(master.actual_positions(), [0.1, 0.2, 0.3], atol=1e-6)
    master.disable_all()  # idempotent
    assert master.wait_all_disabled(WAIT)


def test_disable_all_from_another_thread_wins_over_a_ticking_servo_thread(
    master: DriveBus, tap: Tap
) -> None:
    master.enable(timeout=WAIT)
    hold = master.actual_positions()
    stop = threading.Event()
    errors: list[BaseException] = []

    def servo() -> None:
        try:
            while not stop.is_set():
                master.write_setpoints(hold)
                master.sync()
                time.sleep(0.001)
        except (DriveError, ValueError, can.CanError) as exc:  # reported below
            errors.append(exc)

    thread = threading.Thread(target=servo)
    thread.start()
    try:
        time.sleep(0.05)
        master.disable_all()
        after = len(tap.messages)
        assert master.wait_all_disabled(WAIT)
        time.sleep(0.05)
    finally:
        stop.set()
        thread.join()
    assert not errors
    assert eventually(lambda: len(tap.messages) > after)
    decoded = [frames.decode(m) for m in list(tap.messages)]
    for node in NODES:
        words = [
            f.controlword for f in decoded if isinstance(f, frames.Rpdo1) and f.node_id == node
        ]
        first_off = words.index(CW_DISABLE_VOLTAGE)
        assert CW_ENABLE_OPERATION in words[:first_off]
        assert set(words[first_off:]) == {CW_DISABLE_VOLTAGE}
    assert master.states() == [S.SWITCH_ON_DISABLED] * 3


def test_following_error_faults_the_drive_and_the_master_hears_the_emcy(
    master: DriveBus,
) -> None:
    emcys: list[tuple[int, int, int, bytes]] = []
    master.on_emcy = lambda *args: emcys.append(args)
    master.enable(timeout=WAIT)
    setpoints = master.actual_positions()
    setpoints[1] += 1.0  # node 2: far beyond the 0.2 rad window
    for _ in range(3):
        master.write_setpoints(setpoints)
        master.sync()
        time.sleep(0.01)
    assert eventually(lambda: master.states()[1] is S.FAULT)
    assert eventually(lambda: master.faults() == {2: 0x8611})
    assert (2, 0x8611, 0x21, b"\x00" * 5) in emcys
    assert master.states()[0] is S.OPERATION_ENABLED
    assert master.all_disabled() is False
    with pytest.raises(DriveError, match="node 2"):
        master.enable(timeout=0.0)  # no time to reset the fault: names the node
    assert master.wait_all_disabled(WAIT)  # a failed enable leaves every drive off
    master.write_setpoints(master.actual_positions())
    master.enable(timeout=WAIT)  # fault reset, then the enable sequence
    assert master.all_enabled()
    assert master.faults() == {}
    assert (2, 0x0000, 0x00, b"\x00" * 5) in emcys


def test_enable_names_the_node_that_does_not_follow(channel: str) -> None:
    with SimulatedDriveRack([DriveParams(1)], channel=channel):
        rack2 = SimulatedDriveRack([DriveParams(2)], channel=channel).start()
        with DriveBus([1, 2], channel=channel, heartbeat_period=0.1) as master:
            rack2.close()  # node 2 unplugged
            with pytest.raises(DriveError, match="node 2 reports SWITCH_ON_DISABLED") as err:
                master.enable(timeout=0.5)
            assert "node 1" not in str(err.value)
            assert master.wait_all_disabled(WAIT)


def test_a_silent_node_is_reported_lost(channel: str) -> None:
    lost: list[int] = []
    with SimulatedDriveRack([DriveParams(1)], channel=channel, heartbeat_period=0.05):
        rack2 = SimulatedDriveRack([DriveParams(2)], channel=channel, heartbeat_period=0.05)
        rack2.start()
        with DriveBus(
            [1, 2], channel=channel, heartbeat_period=0.05, on_node_lost=lost.append
        ) as master:
            assert eventually(lambda: all(a < 0.15 for a in master.heartbeat_ages().values()))
            assert master.lost_nodes() == []
            rack2.close()
            assert eventually(lambda: lost == [2])
            assert master.lost_nodes() == [2]
            assert master.heartbeat_ages()[2] > 0.15
            assert master.heartbeat_ages()[1] < 1.0


def test_close_disables_and_puts_the_nodes_in_pre_operational(
    channel: str, rack: SimulatedDriveRack
) -> None:
    master = DriveBus(NODES, channel=channel).start()
    master.enable(timeout=WAIT)
    master.close()
    master.close()  # idempotent
    assert eventually(lambda: all(rack.nmt_state(n) is NmtState.PRE_OPERATIONAL for n in NODES))
    assert all(d.state is S.SWITCH_ON_DISABLED for d in rack.drives.values())


def test_rack_nmt_stop_silences_pdos_and_reset_node_boots(
    channel: str, rack: SimulatedDriveRack, tap: Tap
) -> None:
    with can.Bus(interface="virtual", channel=channel) as bus:
        bus.send(frames.encode_nmt(frames.NmtCommand.START))
        assert eventually(lambda: rack.nmt_state(2) is NmtState.OPERATIONAL)
        bus.send(frames.encode_nmt(frames.NmtCommand.STOP, 2))
        assert eventually(lambda: rack.nmt_state(2) is NmtState.STOPPED)
        tap.messages.clear()
        bus.send(frames.encode_sync())
        assert eventually(
            lambda: {f.node_id for f in tap.frames() if isinstance(f, frames.Tpdo1)} == {1, 3}
        )
        bus.send(frames.encode_nmt(frames.NmtCommand.RESET_NODE, 2))
        assert eventually(lambda: frames.Heartbeat(2, NmtState.BOOT_UP) in tap.frames())
        assert rack.nmt_state(2) is NmtState.PRE_OPERATIONAL


def test_write_setpoints_rejects_bad_input_naming_the_node(master: DriveBus) -> None:
    with pytest.raises(ValueError, match=r"expected 3 positions for nodes \[1, 2, 3\]"):
        master.write_setpoints(np.zeros(2))
    with pytest.raises(ValueError, match=r"node 2 \(index 1\) is nan"):
        master.write_setpoints([0.0, math.nan, 0.0])
    with pytest.raises(ValueError, match="node 3"):
        master.write_setpoints([0.0, 0.0, 3000.0])


@pytest.mark.parametrize("suffix", [".log", ".asc"])
def test_bus_log_decodes_with_the_shipped_dbc(
    channel: str, rack: SimulatedDriveRack, tmp_path: Path, suffix: str
) -> None:
    path = tmp_path / f"bus{suffix}"
    with DriveBus(NODES, channel=channel, log_path=path) as master:
        master.enable(timeout=WAIT)
        for k in range(10):
            master.write_setpoints(master.actual_positions() + 0.001 * k)
            master.sync()
            assert master.wait_feedback(WAIT)
        master.disable_all()
        assert master.wait_all_disabled(WAIT)
        assert eventually(
            lambda: all(s is NmtState.OPERATIONAL for s in master.nmt_states().values())
        )
    db = cantools.database.load_file(DBC)
    names: dict[str, list[dict]] = {}
    for message in can.LogReader(path):
        decoded = db.decode_message(message.arbitration_id, bytes(message.data))
        names.setdefault(db.get_message_by_frame_id(message.arbitration_id).name, []).append(
            decoded
        )
    assert len(names["SYNC"]) >= 10
    assert any(d["Command"] == "START" for d in names["NMT"])
    for n in NODES:
        commands = [str(d["Controlword"]) for d in names[f"RPDO1_{n}"]]
        assert "EnableOperation" in commands and "DisableVoltage" in commands
        tpdos = names[f"TPDO1_{n}"]
        assert any(d["SW_OperationEnabled"] == 1 for d in tpdos)
        assert tpdos[-1]["SW_SwitchOnDisabled"] == 1
        assert tpdos[0]["PositionActual"] == pytest.approx(0.1 * n, abs=1e-6)
        assert any(str(d["NmtState"]) == "OPERATIONAL" for d in names.get(f"HEARTBEAT_{n}", []))


def test_enable_right_after_a_fault_resets_it_and_enables(master: DriveBus) -> None:
    master.enable(timeout=WAIT)
    setpoints = master.actual_positions()
    setpoints[1] += 1.0  # node 2: following error
    for _ in range(3):
        master.write_setpoints(setpoints)
        master.sync()
        time.sleep(0.01)
    assert eventually(lambda: master.states()[1] is S.FAULT)
    master.write_setpoints(master.actual_positions())
    # The cached state is FAULT when the reset goes out: the wait must not take that
    # for the drive's answer.
    master.enable(timeout=WAIT)
    assert master.all_enabled() and master.faults() == {}


def test_an_unchanged_setpoint_is_sent_again_only_after_rpdo_refresh_ticks(
    channel: str, rack: SimulatedDriveRack, tap: Tap
) -> None:
    def enabled_reported() -> bool:  # the tap has every frame of enable(): its last
        return all(any(isinstance(f, frames.Tpdo1) and f.node_id == node  # RPDO1s came
                       and state_from_statusword(f.statusword)  # before these answers
                       is Cia402State.OPERATION_ENABLED for f in tap.frames())
                   for node in NODES)

    def syncs_seen(n: int) -> bool:  # the tap has every RPDO1 sent before the n-th SYNC
        return sum(1 for f in tap.frames() if isinstance(f, frames.Sync)) >= n

    with DriveBus(NODES, channel=channel, rpdo_refresh=4) as m:
        m.enable(timeout=WAIT)
        hold = m.actual_positions()
        # Under load the tap's receiver lags the bus: wait for enable()'s frames to reach
        # it before clearing, and for the ten ticks' frames before counting.
        assert eventually(enabled_reported)
        tap.messages.clear()
        for _ in range(10):
            m.write_setpoints(hold)
            m.sync()
            assert m.wait_feedback(WAIT)
        assert eventually(lambda: syncs_seen(10))
        per_node = [sum(1 for f in tap.frames() if isinstance(f, frames.Rpdo1)
                        and f.node_id == node) for node in NODES]
        assert per_node == [2, 2, 2]  # ticks 5 and 10 (refresh), not all ten
        moved = hold.copy()
        moved[0] += 0.001
        tap.messages.clear()
        m.write_setpoints(moved)
        m.sync()
        assert m.wait_feedback(WAIT)
        assert eventually(lambda: any(isinstance(f, frames.Tpdo1) for f in tap.frames()))
        rpdos = [f for f in tap.frames() if isinstance(f, frames.Rpdo1)]
        assert [f.node_id for f in rpdos] == [1]  # a change goes out at once

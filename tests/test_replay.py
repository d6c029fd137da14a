"""Record any source to JSON Lines and replay it exactly; pacing, ordering and bad files."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from conftest import SHARED_DATA, ListSource, assert_same_frames, bodies

from gesture_bridge.frames import GroundTruth
from gesture_bridge.sources import (
    ReplaySource,
    SourceFormatError,
    SourceSpecError,
    open_source,
    record,
    record_stream,
    register_source,
    source_schemes,
)
from gesture_bridge.tracking.filters import FrameFilter

DATA = SHARED_DATA
GRAB = DATA / "leap_v6" / "grab.json"
KINECT = DATA / "kinect_v2" / "KinectReader_joints_sample.csv"


LABELS = [GroundTruth("UP", 0.0, 1.0), GroundTruth("idle", 1.0, 2.5, "body", {"note": "x"}),
          GroundTruth("SWIPE_UP", 2.5, 3.0, "hand")]


def test_round_trip_is_exact_and_keeps_labels(tmp_path):
    frames = bodies([k / 30 + 1e-9 * k for k in range(90)])
    path = tmp_path / "run.jsonl"
    assert record(ListSource(frames, LABELS), path, metadata={"who": "test"}) == 90
    rep = open_source(f"replay:{path}")
    assert isinstance(rep, ReplaySource) and rep.frame_count == 90
    assert rep.header["source"] == "list:test" and rep.header["metadata"] == {"who": "test"}
    assert rep.labels == LABELS
    assert_same_frames(list(rep.iter_frames()), frames)
    assert_same_frames(list(rep.iter_frames()), frames)   # every pass is the same
    # record -> replay -> record gives the same bytes
    again = tmp_path / "again.jsonl"
    record(rep, again, metadata={"who": "test"})
    assert again.read_text().replace(f"replay:{path}", "list:test") == path.read_text()


@pytest.mark.slow
@pytest.mark.parametrize("spec", [f"leap:{GRAB}", f"kinect-csv:{KINECT}"])
def test_real_recordings_round_trip_exactly(tmp_path, spec):
    for frame in ("G", "sensor"):
        src = open_source(spec, frame=frame)
        path = tmp_path / f"{frame}.jsonl"
        n = record(src, path)
        rep = open_source(f"replay:{path}", frame=frame)
        assert n == rep.frame_count > 100
        assert_same_frames(list(rep.iter_frames()), list(src.iter_frames()))
    # recorded in the sensor frame, replayed in G: the calibration is applied on replay
    assert_same_frames(list(open_source(f"replay:{tmp_path / 'sensor.jsonl'}").iter_frames()),
                        list(open_source(spec).iter_frames()))


def test_limit_keeps_the_labels_that_started(tmp_path):
    frames = bodies([k * 0.1 for k in range(40)])     # 0 .. 3.9 s
    path = tmp_path / "cut.jsonl"
    assert record(ListSource(frames, LABELS), path, limit=12) == 12   # last frame at 1.1 s
    rep = ReplaySource(path)
    assert rep.frame_count == 12 and [lb.gesture for lb in rep.labels] == ["UP", "idle"]


@pytest.mark.slow
async def test_record_stream_from_an_async_source(tmp_path):
    src = open_source(f"leap:{GRAB}")
    path = tmp_path / "live.jsonl"
    assert await record_stream(src, path, limit=50, fast=True) == 50
    assert_same_frames(list(ReplaySource(path).iter_frames()),
                        list(src.iter_frames())[:50])


def test_out_of_order_frame_is_replayed_as_recorded_then_dropped_and_counted(tmp_path):
    ts = [0.0, 0.1, 0.2, 0.15, 0.3, 0.3, 0.4]
    path = tmp_path / "shuffled.jsonl"
    record(ListSource(bodies(ts)), path)
    replayed = list(ReplaySource(path).iter_frames())
    assert [f.timestamp for f in replayed] == ts
    ff = FrameFilter("paper_leap_ur10")
    kept = list(ff.apply(replayed))
    assert [f.timestamp for f in kept] == [0.0, 0.1, 0.2, 0.3, 0.4]
    assert ff.dropped_out_of_order == 2 and ff.frames_in == 7 and ff.frames_out == 5


def write_lines(path: Path, lines: list[str]) -> Path:
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture
def good_lines(tmp_path) -> list[str]:
    path = tmp_path / "good.jsonl"
    record(ListSource(bodies([0.0, 0.1, 0.2]), LABELS[:1]), path)
    return path.read_text().splitlines()


@pytest.mark.parametrize("edit,line,message", [
    (lambda ls: ls.__setitem__(2, ls[2][:-5]), 3, "not JSON"),
    (lambda ls: ls.__setitem__(2, ls[2].replace('"t":', '"time":')), 3, "body frame has no 't'"),
    (lambda ls: ls.__setitem__(3, ls[3].replace('"layout":"coco18"', '"layout":"mp33"')), 4,
     "unknown skeleton layout"),
    (lambda ls: ls.__setitem__(2, '{"kind": "gesture"}'), 3, "unknown frame kind"),
    (lambda ls: ls.__setitem__(4, ls[4].replace('"end":1.0', '"end":-1.0')), 5,
     "ends .* before it starts"),
    (lambda ls: ls.__setitem__(2, "[1, 2]"), 3, "JSON object with a 'kind'"),
    (lambda ls: ls.pop(0), 1, "first line must be the header"),
    (lambda ls: ls.__setitem__(0, ls[0].replace('"version":1', '"version":2')), 1,
     "format version 2"),
    (lambda ls: ls.insert(2, ls[0]), 3, "a second header"),
])
def test_malformed_line_is_reported_with_its_line_number(tmp_path, good_lines, edit, line,
                                                         message):
    lines = list(good_lines)
    edit(lines)
    path = write_lines(tmp_path / "bad.jsonl", lines)
    with pytest.raises(SourceFormatError, match=rf"bad.jsonl:{line}: .*{message}"):
        open_source(f"replay:{path}")


def test_a_frame_with_wrong_shapes_is_refused(tmp_path, good_lines):
    d = json.loads(good_lines[1])
    d["confidence"] = d["confidence"][:-1]
    path = write_lines(tmp_path / "short.jsonl", [good_lines[0], json.dumps(d)])
    with pytest.raises(SourceFormatError, match=r"short.jsonl:2: .*needs 18 confidences"):
        ReplaySource(path)


async def test_stream_is_paced_at_the_recorded_timestamps(tmp_path):
    ts = [10.0, 10.5, 10.75, 10.7, 12.0]   # one late frame: handed out at once, not skipped
    path = tmp_path / "paced.jsonl"
    record(ListSource(bodies(ts)), path)
    now = [100.0]
    sleeps: list[float] = []

    async def fake_sleep(dt: float) -> None:
        sleeps.append(dt)
        now[0] += dt

    rep = ReplaySource(path)
    handed: list[tuple[float, float]] = []
    async for f in rep.stream(clock=lambda: now[0], sleep=fake_sleep):
        handed.append((f.timestamp, now[0]))
        assert f.arrival_ns > 0
    assert [t for t, _ in handed] == ts
    assert [w for _, w in handed] == pytest.approx([100.0, 100.5, 100.75, 100.75, 102.0])
    assert sleeps == pytest.approx([0.5, 0.25, 1.25])
    sleeps.clear()
    assert len([f async for f in rep.stream(fast=True, clock=lambda: now[0],
                                            sleep=fake_sleep)]) == 5
    assert all(s == 0 for s in sleeps)


def test_source_registry_and_spec_errors(tmp_path):
    assert {"synthetic", "replay", "leap", "leap-ws", "kinect-csv"} <= set(source_schemes())
    with pytest.raises(SourceSpecError, match="unknown source scheme 'kafka'"):
        open_source("kafka:topic")
    with pytest.raises(SourceSpecError, match="no scheme"):
        open_source("run.jsonl")
    with pytest.raises(SourceSpecError, match="names no file"):
        open_source("replay:")
    with pytest.raises(SourceSpecError, match="no such file"):
        open_source(f"replay:{tmp_path / 'nope.jsonl'}")
    with pytest.raises(SourceSpecError, match="frame must be"):
        open_source(f"leap:{GRAB}", frame="robot")
    register_source("test-list", lambda spec, **kw: ListSource(bodies([0.0])), replace=True)
    assert open_source("test-list:x").labels == []
    with pytest.raises(ValueError, match="already registered"):
        register_source("replay", lambda spec, **kw: None)


@pytest.mark.slow
def test_synthetic_source_records_and_replays_exactly(tmp_path):
    performer = pytest.importorskip("gesture_bridge.sources.performer")
    if not hasattr(performer, "Performer"):
        pytest.skip("gesture_bridge.sources.performer has no Performer yet")
    script = tmp_path / "s.yaml"
    script.write_text("steps:\n  - gesture: UP, for: 1.0s\n  - gesture: SWIPE_RIGHT\n"
                      "  - gesture: idle, for: 0.5s\n")
    src = open_source(f"synthetic:{script}", seed=3)
    first = list(src.iter_frames())
    assert first and {f.frame_id for f in first} == {"G"}
    assert_same_frames(list(src.iter_frames()), first)          # seeded: every pass the same
    assert src.labels
    path = tmp_path / "syn.jsonl"
    record(src, path)
    rep = ReplaySource(path)
    assert rep.labels == src.labels
    assert_same_frames(list(rep.iter_frames()), first)

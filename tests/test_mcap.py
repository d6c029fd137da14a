"""MCAP recordings: the file as the mcap library reads it, exact replay, the controller's
traffic and the decoder's state, replay giving the live run's commands, and bad files."""

from __future__ import annotations

import asyncio
import json
import threading
import time
from pathlib import Path

import pytest
from conftest import SHARED_DATA, LineClient, ListSource, assert_same_frames, bodies
from mcap.reader import make_reader
from mcap.writer import Writer

from gesture_bridge.controller import ControllerDaemon, ControllerOptions
from gesture_bridge.frames import BodyFrame, GroundTruth, frame_to_dict
from gesture_bridge.recording import McapRecorder, McapReplaySource, check_recording
from gesture_bridge.recording import schemas as s
from gesture_bridge.sources import (
    ReplaySource,
    SourceFormatError,
    SourceSpecError,
    open_source,
    record,
    record_stream,
)

ROOT = Path(__file__).resolve().parents[1]
BODY = ROOT / "vocabularies" / "body_jog.yaml"
GRAB = SHARED_DATA / "leap_v6" / "grab.json"
KINECT = SHARED_DATA / "kinect_v2" / "KinectReader_joints_sample.csv"


def script(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "script.yaml"
    path.write_text("performer: {seed: 5, height: 1.75}\nsteps:\n" + body)
    return path


HAND_SCRIPT = ("  - gesture: idle, for: 0.3s, modality: hand\n  - gesture: SWIPE_LEFT\n"
               "  - gesture: idle, for: 0.3s\n")
MIXED_SCRIPT = "  - gesture: idle, for: 0.4s\n  - gesture: UP, for: 0.6s\n" + HAND_SCRIPT


# --- the file, as the mcap library reads it ---------------------------------------------

def test_the_file_has_foxglove_and_raw_channels_every_message_and_no_gaps(tmp_path):
    path = tmp_path / "run.mcap"
    spec = f"synthetic:{script(tmp_path, MIXED_SCRIPT)}"
    src = open_source(spec)
    n = record(src, path)
    frames = list(src.iter_frames())
    n_body = sum(isinstance(f, BodyFrame) for f in frames)
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        schemas = {sc.id: sc for sc in summary.schemas.values()}
        channels = {ch.topic: ch for ch in summary.channels.values()}
        counts = summary.statistics.channel_message_counts
        by_topic = {t: counts[ch.id] for t, ch in channels.items()}
        seqs: dict[str, list[int]] = {}
        for _, ch, msg in reader.iter_messages(log_time_order=False):
            seqs.setdefault(ch.topic, []).append(msg.sequence)
            json.loads(msg.data)                      # every message is JSON
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    want = {"/frames/body": "gesture_bridge.BodyFrame", "/frames/hand": "gesture_bridge.HandFrame",
            "/skeleton": "foxglove.SceneUpdate", "/hands": "foxglove.SceneUpdate",
            "/labels": "gesture_bridge.Label"}
    for topic, schema in want.items():
        ch = channels[topic]
        assert ch.message_encoding == "json"
        assert schemas[ch.schema_id].name == schema
        assert schemas[ch.schema_id].encoding == "jsonschema"
        json.loads(schemas[ch.schema_id].data)        # a JSON Schema
    assert by_topic["/frames/body"] == by_topic["/skeleton"] == n_body
    assert by_topic["/frames/hand"] == by_topic["/hands"] == n - n_body
    assert n_body > 10 and n - n_body > 10
    assert by_topic["/labels"] == len(src.labels) >= 4
    for topic, got in seqs.items():                   # no gaps: nothing dropped
        assert got == list(range(len(got))), topic
    assert meta[s.FORMAT]["source"] == spec
    assert json.loads(meta[s.RECORDER_METADATA]["dropped"]) == {}
    check = check_recording(path)
    assert check.gaps == 0 and check.dropped == {}
    assert check.counts() == by_topic


def test_scene_entities_follow_the_foxglove_schema(tmp_path):
    jsonschema = pytest.importorskip("jsonschema")
    path = tmp_path / "mixed.mcap"
    record(open_source(f"synthetic:{script(tmp_path, MIXED_SCRIPT)}"), path)
    validators: dict[str, object] = {}
    seen: dict[str, int] = {}
    with open(path, "rb") as fh:
        for sc, ch, msg in make_reader(fh).iter_messages(log_time_order=False):
            if seen.get(ch.topic, 0) >= 3:              # the first few of every topic
                continue
            seen[ch.topic] = seen.get(ch.topic, 0) + 1
            if sc.name not in validators:
                schema = json.loads(sc.data)
                validators[sc.name] = jsonschema.validators.validator_for(schema)(schema)
            validators[sc.name].validate(json.loads(msg.data))
    assert set(seen) >= {"/skeleton", "/hands", "/frames/body", "/frames/hand", "/labels"}


# --- exact replay -----------------------------------------------------------------------

LABELS = [GroundTruth("UP", 0.0, 1.0), GroundTruth("idle", 1.0, 2.5, "body", {"note": "x"})]


def test_round_trip_gives_the_jsonl_replays_frames_and_labels(tmp_path):
    frames = bodies([k / 30 + 1e-9 * k for k in range(60)])
    mc, jl = tmp_path / "run.mcap", tmp_path / "run.jsonl"
    assert record(ListSource(frames, LABELS), mc, metadata={"who": "test"}) == 60
    record(ListSource(frames, LABELS), jl, metadata={"who": "test"})
    rep = open_source(f"replay:{mc}")
    assert isinstance(rep, McapReplaySource) and rep.frame_count == 60 and rep.gaps == 0
    js = open_source(f"replay:{jl}")
    assert isinstance(js, ReplaySource)
    assert rep.header == js.header
    assert rep.labels == js.labels == LABELS
    assert_same_frames(list(rep.iter_frames()), frames)
    assert_same_frames(list(rep.iter_frames()), list(js.iter_frames()))   # every pass the same
    # record -> replay -> record: the same frames again
    again = tmp_path / "again.mcap"
    record(rep, again)
    assert_same_frames(list(open_source(f"replay:{again}").iter_frames()), frames)


async def test_replay_is_paced_as_the_jsonl_replay(tmp_path):
    frames = bodies([0.0, 0.1, 0.25, 0.2, 0.4])          # one out of order: handed out at once
    for name in ("p.mcap", "p.jsonl"):
        record(ListSource(frames), tmp_path / name)
    slept: dict[str, list[float]] = {}
    for name in ("p.mcap", "p.jsonl"):
        now = [100.0]
        slept[name] = []

        async def sleep(d, now=now, log=slept[name]):
            log.append(round(d, 9))
            now[0] += d

        got = [f.timestamp async for f in
               open_source(f"replay:{tmp_path / name}").stream(clock=lambda now=now: now[0],
                                                                sleep=sleep)]
        assert got == [0.0, 0.1, 0.25, 0.2, 0.4]
    assert slept["p.mcap"] == slept["p.jsonl"] == [0.1, 0.15, 0.15]


@pytest.mark.slow
@pytest.mark.parametrize("spec", [f"leap:{GRAB}", f"kinect-csv:{KINECT}"])
def test_real_leap_and_kinect_recordings_round_trip(tmp_path, spec):
    for frame in ("G", "sensor"):
        src = open_source(spec, frame=frame)
        path = tmp_path / f"{frame}.mcap"
        n = record(src, path)
        rep = open_source(f"replay:{path}", frame=frame)
        assert n == rep.frame_count > 100
        assert_same_frames(list(rep.iter_frames()), list(src.iter_frames()))
    # recorded in the sensor frame, replayed in G: the calibration is applied on replay
    assert_same_frames(list(open_source(f"replay:{tmp_path / 'sensor.mcap'}").iter_frames()),
                list(open_source(spec).iter_frames()))
    # and /tf places the sensor in G, so the 3D panel draws its frames
    sensor = "leap" if spec.startswith("leap") else "kinect"
    with open(tmp_path / "sensor.mcap", "rb") as fh:
        tfs = [json.loads(m.data) for _, _, m in make_reader(fh).iter_messages(topics=["/tf"])]
    assert {(t["parent_frame_id"], t["child_frame_id"]) for t in tfs[0]["transforms"]} >= {
        ("G", sensor)}


def test_limit_keeps_the_labels_that_started(tmp_path):
    frames = bodies([k * 0.1 for k in range(40)])
    path = tmp_path / "cut.mcap"
    assert record(ListSource(frames, LABELS + [GroundTruth("DOWN", 3.0, 3.5)]), path,
                  limit=12) == 12
    rep = McapReplaySource(path)
    assert rep.frame_count == 12 and [lb.gesture for lb in rep.labels] == ["UP", "idle"]


# --- an observer never blocks: a full queue drops, counts, and shows as a gap -----------

def test_a_full_queue_drops_and_counts_and_the_file_shows_the_gap(tmp_path):
    path = tmp_path / "drops.mcap"
    rec = McapRecorder(path, source="list:test", queue_size=4)
    gate = threading.Event()
    handle = rec._handle

    def slow_handle(*item):
        gate.wait(10.0)                                  # the writer is stuck on the first
        handle(*item)

    rec._handle = slow_handle
    frames = bodies([k * 0.01 for k in range(53)])
    caller = threading.Thread(target=lambda: [rec.frame(f) for f in frames[:50]])
    caller.start()
    caller.join(5.0)
    assert not caller.is_alive(), "a hook blocked on a full queue"
    dropped = rec.dropped["body"]
    assert dropped >= 50 - 5                            # the queue holds 4, the writer 1
    gate.set()
    deadline = time.monotonic() + 10.0
    while rec.written["/frames/body"] < 50 - dropped and time.monotonic() < deadline:
        time.sleep(0.01)
    for f in frames[50:]:                     # three: the queue (4) has room for them now
        rec.frame(f)
    rec.close()
    assert rec.dropped["body"] == dropped
    check = check_recording(path)
    assert check.channels["/frames/body"].messages == 53 - dropped
    assert check.channels["/frames/body"].gaps == dropped
    assert check.channels["/skeleton"].gaps == dropped
    assert check.dropped == {"body": dropped}
    assert McapReplaySource(path).gaps == dropped


# --- bad files ---------------------------------------------------------------------------

def raw_mcap(path: Path, topic: str, schema: str, messages: list[bytes]) -> Path:
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start()
        sid = w.register_schema(schema, "jsonschema", b"{}")
        cid = w.register_channel(topic, "json", sid)
        for i, data in enumerate(messages):
            w.add_message(cid, log_time=i, data=data, publish_time=i, sequence=i)
        w.finish()
    return path


@pytest.fixture
def good(tmp_path) -> Path:
    path = tmp_path / "good.mcap"
    record(ListSource(bodies([k * 0.1 for k in range(300)])), path)
    return path


def test_bad_files_are_refused_naming_the_file_and_the_fault(tmp_path, good):
    data = good.read_bytes()
    cases = {
        "truncated.mcap": (data[: len(data) // 2], "truncated or damaged"),
        "empty.mcap": (b"", "empty file"),
        "text.mcap": (b'{"kind": "header"}\n', "not an MCAP file"),
        "flipped.mcap": (data[:400] + bytes(b ^ 0xFF for b in data[400:900]) + data[900:],
                         "damaged"),
    }
    for name, (content, why) in cases.items():
        p = tmp_path / name
        p.write_bytes(content)
        with pytest.raises(SourceFormatError, match=why) as e:
            open_source(f"replay:{p}")
        assert str(p) in str(e.value), name
    other = raw_mcap(tmp_path / "other.mcap", "/camera", "foxglove.RawImage", [b"{}"])
    with pytest.raises(SourceFormatError, match=r"no frame channel .*this file has /camera"):
        open_source(f"replay:{other}")
    wrong = raw_mcap(tmp_path / "wrong.mcap", "/frames/body", "foxglove.Log", [b"{}"])
    with pytest.raises(SourceFormatError, match="schema 'foxglove.Log'"):
        open_source(f"replay:{wrong}")
    d = frame_to_dict(bodies([0.0])[0])
    del d["layout"]
    bad = raw_mcap(tmp_path / "bad.mcap", "/frames/body", "gesture_bridge.BodyFrame",
                   [json.dumps(frame_to_dict(bodies([0.0])[0])).encode(), json.dumps(d).encode()])
    with pytest.raises(SourceFormatError,
                       match=r"bad\.mcap: /frames/body message 1: body frame has no 'layout'"):
        open_source(f"replay:{bad}")
    notjson = raw_mcap(tmp_path / "nj.mcap", "/frames/hand", "gesture_bridge.HandFrame", [b"{"])
    with pytest.raises(SourceFormatError, match=r"nj\.mcap: /frames/hand message 0: not JSON"):
        open_source(f"replay:{notjson}")
    with pytest.raises(SourceSpecError, match="no such file"):
        open_source(f"replay:{tmp_path / 'missing.mcap'}")
    with pytest.raises(ValueError, match="MCAP only"):
        asyncio.run(record_stream(ListSource([]), tmp_path / "x.jsonl",
                                  decoder=("127.0.0.1", 1)))


# --- the controller's traffic and the decoder's state, against a real decoder ------------

def controller(port: int, source: str, **kw) -> ControllerDaemon:
    return ControllerDaemon(ControllerOptions(vocabularies=[str(BODY)], source=source,
                                              decoder=f"127.0.0.1:{port}", **kw),
                            out=lambda line: None)


def commands(report) -> list[tuple]:
    return [(round(r.command.t, 6), r.command.line, r.command.kind) for r in report.commands]


@pytest.mark.e2e
async def test_recorded_controller_run_replays_to_the_same_commands(decoder, tmp_path):
    path = script(tmp_path, "  - gesture: idle, for: 0.5s\n  - gesture: LEFT, for: 0.8s\n"
                            "  - gesture: idle, for: 0.8s\n  - gesture: DOWN, for: 0.6s\n"
                            "  - gesture: idle, for: 0.5s\n")
    mc = tmp_path / "live.mcap"
    live = await controller(decoder.port, f"synthetic:{path}", fast=True, record=str(mc)).run()
    check = check_recording(mc)
    assert check.gaps == 0 and check.dropped == {}
    n = check.counts()
    assert n["/frames/body"] + n["/frames/hand"] == live.frames
    assert n["/skeleton"] == n["/frames/body"] and n["/hands"] == n["/frames/hand"]
    assert n["/commands"] == live.commands_seen == n["/replies"]
    assert n["/Body_Gestures"] == live.events_seen
    assert n["/decoder/state"] >= 1 and n["/decoder/joint_states"] == n["/decoder/state"]
    assert n["/log"] >= 1
    with open(mc, "rb") as fh:
        msgs: dict[str, list[dict]] = {}
        for _, ch, m in make_reader(fh).iter_messages(log_time_order=False):
            msgs.setdefault(ch.topic, []).append(json.loads(m.data))
    cmds = {c["id"]: c for c in msgs["/commands"]}
    assert [(round(c["t"], 6), c["line"], c["kind"]) for c in msgs["/commands"]] == \
        commands(live)
    for r in msgs["/replies"]:                      # every reply names its command, with rtt
        assert r["line"] == cmds[r["command"]]["line"]
        if r["ok"]:
            assert r["reply"].split()[1] == "OK" and r["rtt_ns"] > 0
    st = msgs["/decoder/state"][-1]
    assert set(st["arms"]) == {"left", "right"} and len(st["arms"]["left"]["q"]) == 7
    assert len(st["arms"]["left"]["tcp"]) == 7 and st["drives"] == "enabled"
    assert {j["name"] for j in msgs["/decoder/joint_states"][-1]["joints"]} >= {"left_j0"}
    # the monitor never took control: the controller kept its control session throughout
    assert all(r.ok for r in live.commands if r.command.kind == "motion")

    replay = await controller(decoder.port, f"replay:{mc}", fast=True).run()
    assert (live.dropped_frames, replay.dropped_frames) == (0, 0)
    assert commands(replay) == commands(live)
    assert [c[1] for c in commands(live) if c[2] == "motion"] == ["JOG arm=left axis=+y",
                                                                  "JOG arm=left axis=-x"]


@pytest.mark.e2e
async def test_record_with_a_decoder_records_its_state_as_a_monitor(decoder, tmp_path):
    path = tmp_path / "rec.mcap"
    src = open_source(f"synthetic:{script(tmp_path, '  - gesture: idle, for: 0.6s')}")
    task = asyncio.create_task(record_stream(src, path, decoder=("127.0.0.1", decoder.port),
                                             state_rate=50))
    while not decoder.server.connections and not task.done():
        await asyncio.sleep(0.01)
    owner = await LineClient.connect(decoder.port)       # the recorder is no control owner:
    assert (await owner.ok("HELLO role=control"))["role"] == "control"
    await owner.close()
    n = await task
    check = check_recording(path)
    assert check.gaps == 0
    c = check.counts()
    assert c["/frames/body"] + c["/frames/hand"] == n > 10
    assert c["/decoder/state"] >= 5 and c["/robot"] == c["/decoder/state"]
    assert check.channels["/decoder/joint_states"].schema == "foxglove.JointStates"
    assert assert_same_frames(list(open_source(f"replay:{path}").iter_frames()),
                       list(src.iter_frames())) is None


# --- the CLI and the documented layout ----------------------------------------------------

def test_record_subcommand_writes_mcap_and_names_a_bad_output(tmp_path, capsys):
    from gesture_bridge_cli.cli import main

    out = tmp_path / "cli.mcap"
    spec = f"synthetic:{script(tmp_path, HAND_SCRIPT)}"
    assert main(["record", "--source", spec, "-o", str(out), "--limit", "40"]) == 0
    assert "recorded 40 frames" in capsys.readouterr().out
    assert McapReplaySource(out).frame_count == 40
    assert main(["record", "--source", spec, "-o", str(tmp_path / "no" / "x.mcap")]) == 2
    assert f"{tmp_path / 'no' / 'x.mcap'}: cannot write" in capsys.readouterr().err


def test_the_foxglove_layout_shows_only_topics_the_recorder_writes():
    layout = json.loads((ROOT / "docs" / "foxglove" / "gesture-bridge.json").read_text())
    written = {t.name for t in s.TOPICS}
    used = set()
    for panel in layout["configById"].values():
        used |= set(panel.get("topics", {}))
        used |= {p["value"].split(".")[0] for p in panel.get("paths", [])}
        used |= {panel[k] for k in ("topicPath", "diffTopicPath", "topicToRender") if k in panel}
    assert used and used <= written, used - written

    def panels(node):
        return [node] if isinstance(node, str) else panels(node["first"]) + panels(node["second"])
    assert sorted(panels(layout["layout"])) == sorted(layout["configById"])

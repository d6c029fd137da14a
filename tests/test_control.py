"""GestureControl, the controller's decisions, without sockets or clocks."""

from gesture_bridge.control.gesture import GestureControl
from gesture_bridge.recognizers.events import GestureEvent

BINDINGS = {
    "UP": "JOG arm=left axis=+x",
    "DOWN": "JOG arm=left axis=-x",
    "STOP": "STOP",
    "SWIPE_UP": "JOG arm=left axis=+x ttl=1",
    "SLOWER": "SPEED 0.1",
}


def bind(gesture, mode):
    return BINDINGS.get(gesture) if mode == "jog" else None


def ev(gesture, phase, t, modality="body", stop=False):
    return GestureEvent(gesture, phase, t, int(t * 1e9), modality, is_stop=stop)


def make():
    return GestureControl(bind, frozenset({"SWIPE_UP"}), refresh=0.033)


def lines(cmds):
    return [c.line for c in cmds]


def test_held_posture_jogs_refreshes_on_frames_and_halts_on_release():
    c = make()
    out = c.on_event(ev("UP", "start", 1.0))
    assert lines(out) == ["JOG arm=left axis=+x"] and out[0].kind == "motion"
    assert out[0].origin_ns == int(1.0 * 1e9)
    assert c.on_frame("body", 1.02, 0) == []               # not yet due
    refresh = c.on_frame("body", 1.034, 5)
    assert lines(refresh) == ["JOG arm=left axis=+x"] and refresh[0].kind == "refresh"
    # another modality's frames do not refresh
    assert c.on_frame("hand", 1.2, 0) == []
    assert c.on_event(ev("UP", "hold", 1.1)) == []         # hold events do not send by themselves
    assert lines(c.on_event(ev("UP", "end", 1.5))) == ["HALT"]
    assert c.on_frame("body", 1.6, 0) == []                # nothing left to refresh


def test_no_frames_means_no_refresh_so_the_decoder_ttl_stops_the_robot():
    c = make()
    c.on_event(ev("UP", "start", 1.0))
    assert c.active == {"body": "UP"}
    # the body sensor stalls: hold events and the other modality's frames refresh nothing,
    # so the decoder's ttl ends the jog
    assert c.on_event(ev("UP", "hold", 1.5)) == []
    assert c.on_frame("hand", 1.6, 0) == []
    # when body frames come back, the jog is refreshed at once
    assert lines(c.on_frame("body", 1.7, 0)) == ["JOG arm=left axis=+x"]


def test_stop_goes_out_first_in_every_mode_and_ends_every_jog():
    c = make()
    c.on_event(ev("UP", "start", 1.0))
    c.mode = "program"                                     # a mode in which UP is unbound
    out = c.on_event(ev("STOP", "start", 1.1, stop=True))
    assert lines(out) == ["STOP"] and out[0].kind == "stop"
    assert c.active == {}
    assert c.on_frame("body", 1.2, 0) == []
    assert c.on_event(ev("STOP", "end", 2.0, stop=True)) == []


def test_a_new_gesture_replaces_the_active_jog():
    c = make()
    c.on_event(ev("UP", "start", 1.0))
    assert lines(c.on_event(ev("DOWN", "start", 1.3))) == ["JOG arm=left axis=-x"]
    assert c.active == {"body": "DOWN"}
    assert c.on_event(ev("UP", "end", 1.35)) == []        # the old one's end is no HALT now


def test_a_swipe_sends_one_jog_and_is_not_refreshed():
    c = make()
    out = c.on_event(ev("SWIPE_UP", "start", 2.0, modality="hand"))
    assert lines(out) == ["JOG arm=left axis=+x ttl=1"]
    assert c.on_frame("hand", 2.5, 0) == [] and c.active == {}


def test_non_motion_bindings_are_sent_once():
    c = make()
    assert lines(c.on_event(ev("SLOWER", "start", 1.0))) == ["SPEED 0.1"]
    assert c.on_frame("body", 2.0, 0) == []


def test_unbound_gesture_says_so_and_sends_nothing():
    c = make()
    assert c.on_event(ev("WAVE", "start", 1.0)) == []
    assert "WAVE recognized; it sends nothing in mode jog" in c.feedback[-1]


def test_after_a_reconnect_nothing_moves_until_a_fresh_gesture():
    c = make()
    c.on_link_up(1, 0.0)
    c.on_event(ev("UP", "start", 1.0))
    c.on_link_down(1.5)
    c.on_link_up(2, 1.6)
    assert "no motion until a fresh gesture" in c.feedback[-1]
    # UP is still held: hold events and frames move nothing
    assert c.on_event(ev("UP", "hold", 1.7)) == []
    assert c.on_frame("body", 1.8, 0) == []
    assert c.on_event(ev("UP", "end", 2.0)) == []
    # a fresh start moves again
    assert lines(c.on_event(ev("UP", "start", 3.0))) == ["JOG arm=left axis=+x"]
    assert "motion allowed again" in c.feedback[-2]


def test_swapping_bindings_halts_an_active_jog():
    c = make()
    c.on_event(ev("UP", "start", 1.0))
    out = c.set_binder(lambda g, m: "JOG arm=left axis=-z" if g == "UP" else None, frozenset(),
                       1.2, "vocabulary reloaded")
    assert lines(out) == ["HALT"]
    assert lines(c.on_event(ev("UP", "start", 2.0))) == ["JOG arm=left axis=-z"]

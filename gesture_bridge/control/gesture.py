"""From gesture events to decoder commands: the controller's decisions, pure and clock-free.

:class:`GestureControl` is the state machine between the recognizers and the
link. It turns :class:`~gesture_bridge.recognizers.events.GestureEvent` values
(and the passing of tracking frames) into :class:`Command` values and
human-readable feedback; the asyncio daemon (:mod:`gesture_bridge.controller`)
only moves them around.

Rules:

- **STOP first.** A stop gesture's ``start`` yields ``STOP`` at once, whatever
  the mode, the arm or the link state, and ends every active jog.
- **Hold-to-run.** A gesture bound to ``JOG`` starts a jog on its ``start``; the
  jog is refreshed on later frames of the same modality, at most every
  ``refresh`` seconds of sensor time, for as long as the recognizer has not
  ended it; its ``end`` sends ``HALT``. No frames → no refresh → the decoder's
  ttl stops the robot: a stalled sensor or a dead controller never leaves the
  robot moving.
- **Swipes are pulses.** A discrete gesture (one that never ends: a swipe)
  sends its command once; bound to ``JOG``, its ``ttl=`` (set in the
  vocabulary) is how long the arm moves. The decoder's hold-to-run ends it;
  any later gesture replaces it.
- **No motion on stale intent.** After the link (re)connects, nothing moves
  until a *fresh* gesture begins (a ``start`` seen after the reconnect); a
  gesture that was held across the drop does not resume.
- **One jog per modality** and a new gesture replaces the old one (the decoder
  also replaces the last JOG of an arm).
- Every change of what the system believes is a feedback line (the
  multi-robot paper's lesson: tell the person what the system believes).
- **Deliberate acts show their build-up.** A gesture that is held on purpose before it
  counts (``progress: true`` in the vocabulary: the open palm that switches the arm) sends
  ``progress`` events while it builds up; each is a feedback line saying what it will do
  (``OPEN_PALM: arming arm=right 40%``), so the person sees it coming and can let go.
- **Directives** (:data:`DIRECTIVES`: bindings starting with ``@``) are the
  controller's own acts, never sent to the decoder. ``@mode`` and ``@arm`` are decided
  here: each ends every active jog with a HALT and says so (``@arm next`` steps through
  the robot's :attr:`GestureControl.arms`, then ``both``; the binder reads
  :attr:`GestureControl.arm` to fill ``{arm}``). ``@task`` and ``@save`` come out as
  ``directive`` commands for :class:`~gesture_bridge.control.teaching.Teaching`. A
  malformed directive or argument (an unknown mode, an arm the robot lacks) is a
  feedback line naming the gesture and the directive; nothing is sent.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

from decoder import protocol
from gesture_bridge.recognizers.events import GestureEvent

CommandKind = Literal["stop", "motion", "refresh", "halt", "other", "directive"]

DIRECTIVES: dict[str, str] = {
    "@mode": "@mode NAME | @mode next: switch the controller's mode",
    "@task": "@task next | @task NAME: start the next task of the program being taught",
    "@save": "@save: save the program being taught",
    "@arm": "@arm left | @arm right | @arm both | @arm next: select the arm {arm} names",
}
"""Bindings that the controller executes itself instead of sending them to the decoder."""


def check_directive(template: str) -> str | None:
    """Why a ``@`` binding is malformed, or None."""
    words = template.split()
    if not words or words[0] not in DIRECTIVES:
        return (f"unknown controller directive {words[0] if words else template!r} (known: "
                f"{', '.join(DIRECTIVES)})")
    name, args = words[0], words[1:]
    if name == "@save" and args:
        return "@save takes no argument"
    if name in ("@mode", "@task", "@arm") and len(args) != 1:
        return f"{DIRECTIVES[name]} (exactly one argument)"
    if name == "@arm" and args[0] not in ("left", "right", "both", "next"):
        return f"@arm {args[0]!r}: use left, right, both or next"
    return None


@dataclass(frozen=True, slots=True)
class Command:
    """One line for the decoder and where it came from."""

    line: str
    """Protocol v1 request without a sequence number (the link adds it)."""
    kind: CommandKind
    gesture: str
    t: float
    """Sensor time of the frame that caused it."""
    origin_ns: int
    """Arrival (monotonic ns) of the frame that completed the gesture: the latency origin."""


@dataclass(slots=True)
class _ActiveJog:
    gesture: str
    line: str
    modality: str
    last_sent_t: float


Binder = Callable[[str, str], "str | None"]
"""``(gesture, mode) -> command line or None``, with placeholders already filled (the
controller's binder fills ``{arm}`` with :attr:`GestureControl.arm`)."""


@dataclass
class GestureControl:
    """Decides what to send for each gesture event and frame.

    Args:
        bind: maps (gesture, mode) to a command line, placeholders filled; None if unbound.
        discrete: names of gestures that never end (swipes).
        mode: the current mode (``jog`` unless the vocabulary says otherwise).
        refresh: sensor seconds between jog refreshes (0.033 s: every body frame,
            every fourth hand frame; 3× inside the decoder's 0.1 s ttl).
    """

    bind: Binder
    discrete: frozenset[str] = frozenset()
    mode: str = "jog"
    refresh: float = 0.033
    modes: tuple[str, ...] = ()
    """The vocabulary's modes, in ``@mode next`` order (empty: any mode name goes)."""
    arm: str = "left"
    """The arm ``{arm}`` names now (``--arm``, then ``@arm`` gestures)."""
    arms: tuple[str, ...] = ("left", "right")
    """The robot's arms (the decoder's HELLO reply says them; the shell sets them)."""
    armed: bool = True
    feedback: list[str] = field(default_factory=list)
    _active: dict[str, _ActiveJog] = field(default_factory=dict)

    def say(self, t: float, text: str) -> None:
        self.feedback.append(f"[{t:9.3f}] {text}")

    @property
    def active(self) -> dict[str, str]:
        """Active jogs: modality → gesture."""
        return {m: a.gesture for m, a in self._active.items()}

    # --- inputs ---------------------------------------------------------------------

    def on_event(self, ev: GestureEvent) -> list[Command]:
        if ev.is_stop:
            if ev.phase != "start":
                if ev.phase == "end":
                    self.say(ev.t, f"{ev.gesture} released")
                return []
            line = self.bind(ev.gesture, self.mode) or "STOP"
            self._active.clear()
            self.say(ev.t, f"{ev.gesture}: STOP, drives off")
            return [Command(line, "stop", ev.gesture, ev.t, ev.arrival_ns)]
        if ev.phase == "start":
            return self._start(ev)
        if ev.phase == "progress":
            line = self.bind(ev.gesture, self.mode)
            if line is not None:
                self.say(ev.t, f"{ev.gesture}: arming {self.describe(line)} "
                               f"{100 * (ev.progress or 0.0):.0f}%")
            return []
        if ev.phase == "end":
            act = self._active.get(ev.modality)
            if act is not None and act.gesture == ev.gesture:
                del self._active[ev.modality]
                self.say(ev.t, f"{ev.gesture} released: HALT")
                return [Command("HALT", "halt", ev.gesture, ev.t, ev.arrival_ns)]
            return []
        return []  # "hold": refreshes are driven by frames (on_frame)

    def on_frame(self, modality: str, t: float, arrival_ns: int) -> list[Command]:
        """A frame of ``modality`` was processed: refresh its hold-to-run jog if due."""
        act = self._active.get(modality)
        if act is None:
            return []
        if t - act.last_sent_t >= self.refresh:
            act.last_sent_t = t
            return [Command(act.line, "refresh", act.gesture, t, arrival_ns)]
        return []

    def on_link_up(self, generation: int, t: float) -> list[Command]:
        """The link (re)connected: forget every jog, move only on a fresh gesture."""
        self._active.clear()
        if generation > 1:
            self.armed = False
            self.say(t, "link re-established: no motion until a fresh gesture")
        return []

    def on_link_down(self, t: float) -> None:
        if self._active:
            self.say(t, "link lost: the decoder halts the robot when its jog ttl runs out")
        self._active.clear()

    def set_mode(self, mode: str, t: float) -> list[Command]:
        out = self._halt_all(t, f"mode {self.mode} → {mode}")
        self.mode = mode
        return out

    def set_binder(self, bind: Binder, discrete: frozenset[str], t: float,
                   why: str) -> list[Command]:
        """Swap the bindings (vocabulary hot reload); active jogs end with a HALT."""
        out = self._halt_all(t, why)
        self.bind, self.discrete = bind, discrete
        return out

    @property
    def arm_choices(self) -> tuple[str, ...]:
        """What ``@arm`` may select: the robot's arms, and ``both`` if it has several."""
        return (*self.arms, "both") if len(self.arms) > 1 else self.arms

    def arm_target(self, word: str) -> str:
        """The arm ``@arm WORD`` selects now (``next``: the one after :attr:`arm`)."""
        if word != "next":
            return word
        choices = self.arm_choices
        return (choices[(choices.index(self.arm) + 1) % len(choices)]
                if self.arm in choices else choices[0])

    def describe(self, line: str) -> str:
        """What a bound line will do, in the words of a progress line (``@arm next`` →
        ``arm=right``, the arm it will select); any other line is itself."""
        words = line.split()
        if len(words) == 2 and words[0] == "@arm":
            return f"arm={self.arm_target(words[1])}"
        return line

    # --- helpers --------------------------------------------------------------------

    def _directive(self, line: str, ev: GestureEvent) -> list[Command]:
        problem = check_directive(line)
        if problem is not None:
            self.say(ev.t, f"{ev.gesture}: {line!r} ignored: {problem}")
            return []
        words = line.split()
        if words[0] == "@mode":
            target = words[1]
            if target == "next" and self.modes:
                target = self.modes[(self.modes.index(self.mode) + 1) % len(self.modes)] \
                    if self.mode in self.modes else self.modes[0]
            if self.modes and target not in self.modes:
                self.say(ev.t, f"{ev.gesture}: @mode {words[1]}: no mode {target!r} "
                               f"(modes: {', '.join(self.modes)})")
                return []
            return self.set_mode(target, ev.t)
        self._active.pop(ev.modality, None)
        if words[0] == "@arm":
            target = self.arm_target(words[1])
            if target not in self.arm_choices:
                self.say(ev.t, f"{ev.gesture}: @arm {words[1]}: this robot has no arm "
                               f"{target!r} ({', '.join(self.arm_choices)})")
                return []
            out = self._halt_all(ev.t, f"{ev.gesture}: arm {self.arm} → {target}")
            self.arm = target
            return out
        return [Command(line, "directive", ev.gesture, ev.t, ev.arrival_ns)]

    def _halt_all(self, t: float, why: str) -> list[Command]:
        had = list(self._active.values())
        self._active.clear()
        self.say(t, why + (": HALT" if had else ""))
        if not had:
            return []
        return [Command("HALT", "halt", had[0].gesture, t, 0)]

    def _start(self, ev: GestureEvent) -> list[Command]:
        line = self.bind(ev.gesture, self.mode)
        if line is None:
            self.say(ev.t, f"{ev.gesture} recognized; it sends nothing in mode {self.mode}")
            return []
        if not self.armed:
            self.armed = True
            self.say(ev.t, "fresh gesture after reconnect: motion allowed again")
        if line.startswith("@"):
            return self._directive(line, ev)
        prev = self._active.pop(ev.modality, None)
        replaced = f" (replaces {prev.gesture})" if prev is not None else ""
        is_jog = protocol.peek_verb(line.encode())[1] == protocol.Jog.VERB
        if not is_jog:
            self.say(ev.t, f"{ev.gesture} → {line}{replaced}")
            return [Command(line, "other", ev.gesture, ev.t, ev.arrival_ns)]
        if ev.gesture in self.discrete:
            self.say(ev.t, f"{ev.gesture} → {line} once{replaced}")
        else:
            self._active[ev.modality] = _ActiveJog(ev.gesture, line, ev.modality, ev.t)
            self.say(ev.t, f"{ev.gesture} → {line} while held{replaced}")
        return [Command(line, "motion", ev.gesture, ev.t, ev.arrival_ns)]

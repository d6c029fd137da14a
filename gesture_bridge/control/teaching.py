"""Teaching a task program by gesture: ``@task``, ``@save`` and recording, pure and clock-free.

:class:`Teaching` is program mode's state (the body-gesture paper's §4, Table 1): the
program being taught, the task being taught now, and the operations sent but not
yet finished. Like :class:`~gesture_bridge.control.gesture.GestureControl` it does no
I/O and reads no clock: directive :class:`~gesture_bridge.control.gesture.Command`
values, decoder replies and events come in (with the sensor time they belong to);
feedback lines and :class:`SaveProgram` requests go out. Writing the file is the
shell's job (:class:`gesture_bridge.controller.ControllerDaemon`), which reports the
outcome back with :meth:`Teaching.saved`.

Rules:

- **Only what finished is taught.** An operation (a programmable request,
  :attr:`decoder.protocol.Request.programmable`: a task primitive, ``MOVE``, ``GRIP``,
  ``SPEED``)
  confirmed with ``OK`` in program mode waits for its ``* DONE`` (matched by the
  motion id of its ``OK``) before it joins the program under the task being taught
  when it was confirmed; ``* ABORTED`` drops it and says why. A lost link drops every
  operation still waiting: its end will never be reported on this connection (and a
  restarted decoder numbers its motions afresh).
- ``@task next`` starts the next task (past the list: ``Task 5``, ``Task 6``, ...);
  ``@task NAME`` goes to the named task.
- ``@save`` asks for the program to be written now (:class:`SaveProgram`); without a
  program file (no ``--program FILE``) it is a feedback line and nothing else.
- A malformed directive (one the vocabulary check would refuse, or one this machine
  does not handle) is a feedback line naming the gesture and the directive, never an
  exception.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from decoder import protocol as p
from gesture_bridge.control.gesture import Command, check_directive
from gesture_bridge.control.program import DASHBOARD_TASKS, Program, ProgramError

TEACHING_DIRECTIVES = ("@task", "@save")
"""The directives :meth:`Teaching.on_directive` handles (``@mode`` and ``@arm`` are
:class:`~gesture_bridge.control.gesture.GestureControl`'s)."""


@dataclass(frozen=True, slots=True)
class SaveProgram:
    """The shell's order: write ``program`` to ``path`` now, then call :meth:`Teaching.saved`."""

    program: Program
    path: str
    t: float
    """Sensor time of the request (the ``@save`` gesture, or the last frame at the end)."""


@dataclass(frozen=True, slots=True)
class _Pending:
    task: str
    line: str
    gesture: str


class Teaching:
    """Program recording, task switching and save requests (see the module docstring).

    Args:
        path: the program file to teach into (``--program FILE``); None: not teaching
            (``@task`` still switches tasks, ``@save`` says there is nothing to save).
        tasks: task names in order (default: the dashboard case's :data:`DASHBOARD_TASKS`).
    """

    def __init__(self, path: str | None = None, tasks: Sequence[str] = ()) -> None:
        self.path = path
        self.program: Program | None = Program(name=Path(path).stem) if path else None
        self.tasks: tuple[str, ...] = tuple(tasks) or DASHBOARD_TASKS
        self.task_index = 0
        self.feedback: list[str] = []
        self._pending: dict[str, _Pending] = {}
        """Operations confirmed but not finished: motion id → what to record."""

    def say(self, t: float, text: str) -> None:
        self.feedback.append(f"[{t:9.3f}] {text}")

    @property
    def teaching(self) -> bool:
        """A program file was given: confirmed operations are recorded."""
        return self.program is not None

    @property
    def current_task(self) -> str:
        i = self.task_index
        return self.tasks[i] if i < len(self.tasks) else f"Task {i + 1}"

    @property
    def pending(self) -> int:
        """Operations confirmed in program mode still waiting for their ``* DONE``."""
        return len(self._pending)

    # --- directives ------------------------------------------------------------------

    def on_directive(self, cmd: Command) -> SaveProgram | None:
        """A ``@task`` or ``@save`` directive from :class:`GestureControl`."""
        words = cmd.line.split()
        problem = check_directive(cmd.line)
        if problem is None and words[0] not in TEACHING_DIRECTIVES:
            problem = f"{words[0]} is not a teaching directive ({', '.join(TEACHING_DIRECTIVES)})"
        if problem is not None:
            self.say(cmd.t, f"{cmd.gesture}: {cmd.line!r} ignored: {problem}")
            return None
        if words[0] == "@save":
            return self.save(cmd.t, gesture=cmd.gesture)
        return self.select_task(words[1], cmd.t, gesture=cmd.gesture)

    def select_task(self, word: str, t: float, *, gesture: str = "@task") -> None:
        """``@task next`` or ``@task NAME``."""
        if word == "next":
            self.task_index += 1
        elif word in self.tasks:
            self.task_index = self.tasks.index(word)
        else:
            self.say(t, f"{gesture}: @task {word}: no task {word!r} (tasks: "
                        f"{', '.join(self.tasks)}, or next)")
            return None
        self.say(t, f"{gesture}: now teaching task {self.current_task!r}")
        return None

    def save(self, t: float, *, gesture: str | None = None) -> SaveProgram | None:
        """A request to write the program now; None (and why) when not teaching."""
        if self.program is None or self.path is None:
            who = f"{gesture}: " if gesture else ""
            self.say(t, f"{who}@save: not teaching (start with --program FILE)")
            return None
        return SaveProgram(self.program, self.path, t)

    def saved(self, request: SaveProgram, error: str | None = None) -> None:
        """The shell wrote ``request`` (or could not: ``error`` says why)."""
        if error is not None:
            self.say(request.t, f"program NOT saved to {request.path}: {error}; "
                                "still teaching, @save to try again")
            return
        self.say(request.t, f"program saved to {request.path} "
                            f"({len(request.program.operations)} operations)")

    # --- the decoder -----------------------------------------------------------------

    def on_reply(self, cmd: Command, reply: p.Ok | p.Err, mode: str) -> None:
        """The decoder answered ``cmd``; an ``OK``'d operation in program mode waits for its end."""
        if (self.program is None or mode != "program" or not isinstance(reply, p.Ok)
                or not p.parse_request(cmd.line).programmable):  # OK: the decoder parsed it
            return
        self._pending[reply.get("motion", "")] = _Pending(self.current_task, cmd.line,
                                                          cmd.gesture)

    def on_decoder_event(self, event: p.Event, t: float) -> None:
        """``* DONE`` teaches the operation it ends, ``* ABORTED`` drops it."""
        if event.name not in ("DONE", "ABORTED") or self.program is None:
            return
        taught = self._pending.pop(event.get("motion", ""), None)
        if taught is None:
            return
        if event.name == "ABORTED":
            self.say(t, f"not taught: {taught.line} was aborted ({event.get('reason', '?')})")
            return
        try:
            self.program.add(taught.task, taught.line, taught.gesture)
        except ProgramError as e:
            self.say(t, f"not taught: {taught.line} ({taught.gesture}): {e}")
            return
        self.say(t, f"taught: {taught.task} / {taught.line} ({taught.gesture}), "
                    f"{len(self.program.operations)} operation(s) so far")

    def on_link_down(self, t: float) -> None:
        """The link dropped: no operation still waiting will report its end."""
        if self._pending:
            lines = ", ".join(x.line for x in self._pending.values())
            self.say(t, f"link lost: not taught (their end was not seen): {lines}")
        self._pending.clear()


__all__ = ["TEACHING_DIRECTIVES", "SaveProgram", "Teaching"]

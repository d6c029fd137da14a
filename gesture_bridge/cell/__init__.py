"""A cell of several robots: reach to select, point to send (issue 13).

- :mod:`.geometry`: the pure reach/point geometry each robot applies in its own sensor
  frame (no shared frame).
- :mod:`.election`: the election as a sans-I/O state machine (at most one robot
  selected; the argument is in its docstring) and its message codec.
- :mod:`.simulation`: thousands of elections over a lossy, late, duplicating network
  with crashing agents, counting double selections.
- :mod:`.fabric`: the Zenoh fabric (the project's only ``zenoh`` import): every key
  expression, presence by liveliness, the election's messages, cues and gesture events.

The robot agent that puts them together is ``gesture-bridge agent``
(:mod:`gesture_bridge_cli.agent`).
"""

"""Gesture vocabularies: the strict YAML loader, units, bindings, merging and the linter.

The package: :mod:`.model` (the loaded values), :mod:`.units`, :mod:`.reader` (YAML
with line numbers), :mod:`.loader`, :mod:`.templates` (bindings against the wire
protocol), :mod:`.merge`, :mod:`.lint` with its skeleton grid :mod:`.skeletons`, and
:mod:`.kinds`, the gesture-kind registry: one module per kind (posture, swipe,
hand_pose, pointing), each one line in :data:`.kinds.KINDS`.

A vocabulary file declares gestures (built from the kinds the recognizers
implement: ``posture``, ``swipe``, ``hand_pose``, ``pointing``) and binds each to a command
template of the decoder's wire protocol, optionally per mode::

    vocabulary: body_jog
    modality: body                   # body | hand
    layout: kinect_v2                # optional: allows joints not in every layout
    modes: [jog, program]            # optional; the controller starts in the first
    defaults: {hold: 200ms, release: 150ms}
    gestures:
      UP:
        kind: posture
        all:
          - direction: {segment: [right_shoulder, right_wrist], axis: up, within: 35deg}
          - above: [right_wrist, head]
            margin: 0.1 torso
      STOP: {kind: posture, stop: true, hold: 100ms, all: [...]}
    bindings:
      UP: "JOG arm={arm} axis=+x"    # every mode
      STOP: "STOP"
      # per mode:   UP: {jog: "JOG arm={arm} axis=+x", program: "HALT"}
      # no command: OPEN_PALM: null

Loading is strict and all-or-nothing: :func:`load_vocabulary` returns a complete
:class:`Vocabulary` or raises :class:`VocabularyError` listing every problem as
``file:line: message`` (an unknown key, joint, finger, kind, mode or verb, a
bad unit or out-of-range value, a gesture defined twice or never bound, a
binding that the protocol parser rejects). Nothing is half-loaded, so a
controller can reload on edit and keep the running vocabulary when the edit is
broken.

Units: ``150mm``, ``0.15m``, ``15cm``; ``1000mm/s``, ``1m/s``; ``30deg``,
``0.5rad``; ``200ms``, ``0.2s``; bare numbers are SI (m, m/s, rad, s). Lengths
in posture conditions may also be body-relative: ``0.15 torso`` (neck to mid-hip)
or ``0.5 shoulder`` (shoulder width).

Gesture keys (all kinds): ``kind``, ``description``, ``stop`` (bool). Postures
and hand poses: ``hold``, ``release``, ``grace`` (dropout ride-out),
``hold_period`` (spacing of ``hold`` events, 0 = every frame; default 100 ms).
Postures: ``max_speed`` (stillness gate), ``all`` (list of conditions:
``above``/``below``/``left_of``/``right_of`` with ``margin``, ``at_height`` with
``within``, ``direction``, ``any``; see :mod:`gesture_bridge.recognizers.posture`).
Swipes: ``fingers``, ``extended``, ``hand``, ``direction`` (up/down/left/right/forward/backward or
``[x, y, z]`` in G), ``within``, ``min_length``, ``min_speed``, ``max_duration``,
``refractory``, ``return_window`` (see :mod:`gesture_bridge.recognizers.swipe`).
Timed gestures also take ``flicker`` (false spells this short neither restart nor count
towards the hold) and ``progress`` (bool: ``progress`` events while building up; see
:mod:`gesture_bridge.recognizers.debounce`).
Hand poses: ``hand``, ``extended``, ``curled``, ``count``, ``grab``, ``pinch``,
``max_speed``, ``still`` (the palm's drift over 0.2 s, a speed), and ``after`` (only right
after that gesture of the same hand) with ``within`` (a duration) and ``travel`` (a length:
the fingers that differ between the two must move; see
:mod:`gesture_bridge.recognizers.sequence`).
Pointing (see :mod:`gesture_bridge.recognizers.pointing`): ``hand``, ``finger``
(index, middle, ring or pinky; default index), ``joints`` (the two joints of that
finger the ray goes through, ``[mcp, tip]`` by default; any two of mcp, pip, dip,
tip), ``thumb`` (curled — the default, so the pistol is not pointing —, extended
or any), ``max_speed``, ``steadiness`` (an angle: the largest RMS wobble of the ray
over ``window``, default 300 ms), and the hold/release timing.

Placeholders of command templates: ``{arm}``, ``{speed}`` (the controller's
settings) and, for the pointing confirm, ``{target}`` and ``{approach}``, filled by
:class:`gesture_bridge.control.point_and_go.PointAndGo`: ``{target}`` becomes ``X Y Z`` (m, in
the robot's base frame, or ``X Y Z frame=NAME``) and ``{approach}`` the approach
distance (m) for the pointed surface. ``{target}`` is allowed only in a ``MOVE``
template, e.g. ``PISTOL: "MOVE arm={arm} {target} approach={approach}"``; it is
validated with the sample target of :data:`PLACEHOLDERS`.
"""

from __future__ import annotations

from .kinds import DEFAULT_TIMING, KINDS, GestureKind, GestureSpec
from .kinds.swipe import DEFAULT_SWIPE
from .lint import STOP_HOLD_WARNING, check_vocabularies, overlaps, run_check
from .loader import load_vocabulary, parse_vocabulary
from .merge import distinct, merge
from .model import Binding, Gesture, Vocabulary, VocabularyError, changed_fingers
from .templates import PLACEHOLDERS, TARGET_VERBS, validate_template
from .units import parse_quantity

__all__ = [
    "DEFAULT_SWIPE", "DEFAULT_TIMING", "KINDS", "PLACEHOLDERS", "STOP_HOLD_WARNING",
    "TARGET_VERBS", "Binding", "Gesture", "GestureKind", "GestureSpec", "Vocabulary",
    "VocabularyError", "changed_fingers", "check_vocabularies", "distinct", "load_vocabulary",
    "merge", "overlaps", "parse_quantity", "parse_vocabulary", "run_check", "validate_template",
]

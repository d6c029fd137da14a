# Hand teleoperation (Leap Motion): the Leap/UR10 client-server paper
# (../shared/papers/leap-client-server-ur10.md, §3; issue 11). One hand drives the tool
# continuously while its thumb and index are held out and its pinky curled (an "L"):
#
#   CLUTCH   thumb and index extended, pinky curled, held 200 ms: engaged. Engaging anchors the hand and the
#            tool where they are, so the motion is relative (let go, move the hand back,
#            clutch again: re-gripping the air). Either tucked again (150 ms)
#            disengages: the arm halts at once.
#   TELEOP   while engaged, every hand frame streams one SERVO (pull-style: at most one
#            outstanding per arm): the palm's displacement through the workspace map, the
#            hand's rotation since engaging as the tool's, and the grab strength as the
#            gripper's opening, open × (1 − μ), with a dead band and a rate limit. A hand lost for longer than `grace` halts.
#   TUCKED_FIST  a fist with the thumb tucked: the hand STOP (drives off), in every state.
#
# Choices where the paper leaves it open:
# - The paper has no clutch (its palm maps absolutely, eq. 16-18). Ours is the "L", not
#   a pinch or the thumb alone: a relaxed hand over the sensor pinches (thumb tip by a
#   finger tip) and has its thumb out most of the time (the performer's idle hand: 88 %
#   and 66 % of frames), its index bent (never extended). The pinky curled keeps the open
#   hand out (the Leap recordings' open hands have every finger extended, and would
#   otherwise clutch). The middle and ring stay free for the grab strength (the mean curl
#   of index..pinky): with the index out and the pinky in it spans about 0.25-0.78, so
#   the dead band is 0.3 (μ ≥ 0.7 closes the gripper, μ ≤ 0.3 opens it fully). A grasp
#   with the L held is no STOP (TUCKED_FIST needs the thumb and index curled), so closing
#   the gripper never stops the robot. A resting hand whose fingers sit on their flags'
#   edges can still clutch (the performer's `rest`): what then moves is the hand's drift
#   times the map's scale.
# - This file is used alone: checked with the others, CLUTCH overlaps hand_jog's OPEN_PALM
#   and pointing's PISTOL (an open hand and the pistol have thumb and index out) and
#   TUCKED_FIST hand_jog's FIST (tests/test_vocabulary_extends.py leaves it out).
# - workspace: fit (the default here) scales the Leap interaction box onto a box in front
#   of the arm (2.34 mm of tool per mm of palm; printed when the controller starts), so a
#   hand at up to ~0.1 m/s keeps the tool under the 250 mm/s reduced-speed cap. paper is
#   eq. 16-18's scale (1 mm of palm → 6.67 mm of tool): a calm 0.1 m/s hand asks 0.67 m/s
#   of the tool, which the cap then holds back (the tool lags). Either applies to the
#   palm's displacement since engaging.

vocabulary: teleop
modality: hand
defaults:
  hold: 150ms
  release: 150ms
  grace: 200ms
  hold_period: 100ms

gestures:
  TUCKED_FIST:
    kind: hand_pose
    stop: true           # recognized in every mode and state, ahead of everything else
    description: a closed fist with the thumb tucked, held
    grab: [0.8, 1.0]
    curled: [thumb, index, middle]

  CLUTCH:
    kind: hand_pose
    description: thumb and index held out, the pinky curled, an L (the teleop dead-man's switch)
    extended: [thumb, index]
    curled: [pinky]
    hold: 200ms
    flicker: 60ms        # a flag dropout of a few frames neither breaks nor counts

  TELEOP:
    kind: teleop
    description: the palm drives the tool, the grab the gripper, while CLUTCH is held
    hand: any
    arm: "{arm}"
    clutch: CLUTCH
    workspace: fit       # the interaction box onto the arm's box (paper: eq. 16-18's 6.67x)
    orientation: offset  # the hand's rotation since engaging, applied to the tool
    grace: 300ms         # a hand lost this long halts the arm
    grip: true
    dead_band: 0.3       # with the index out and the pinky in, the grab spans ~0.25-0.78
    grip_rate: 100mm/s
    ttl: 100ms
    speed: 1.0

bindings:
  TUCKED_FIST: "STOP"
  CLUTCH: null           # the teleop machine engages on it
  TELEOP: null           # the teleop machine streams SERVO

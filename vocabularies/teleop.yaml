# Hand teleoperation (Leap Motion): the Leap/UR10 client-server paper
# (../shared/papers/leap-client-server-ur10.md, §3; issue 11). One hand drives the tool
# continuously while its thumb is held out:
#
#   CLUTCH   the thumb extended, held 150 ms: engaged. Engaging anchors the hand and the
#            tool where they are, so the motion is relative (let go, move the hand back,
#            clutch again: re-gripping the air). The thumb tucked again (held 150 ms)
#            disengages: the arm halts at once.
#   TELEOP   while engaged, every hand frame streams one SERVO (pull-style: at most one
#            outstanding per arm): the palm's displacement through the workspace map, the
#            hand's rotation since engaging as the tool's, and the grab strength of the four
#            fingers (the thumb is the clutch) as the gripper's opening, open × (1 − μ),
#            with a dead band and a rate limit. A hand lost for longer than `grace` halts.
#   TUCKED_FIST  a fist with the thumb tucked: the hand STOP (drives off), in every state.
#
# Choices where the paper leaves it open:
# - The paper has no clutch (its palm maps absolutely, eq. 16-18). Ours is the thumb,
#   not a pinch: a pinch bends the index, so it would move the grab strength that drives
#   the gripper; the thumb is outside the grab strength (the mean curl of the four
#   fingers), so grasping and holding the clutch are independent. A full grasp with the
#   thumb out is no STOP (TUCKED_FIST needs the thumb tucked), so closing the gripper never
#   stops the robot.
# - Checked with the other vocabularies it warns that CLUTCH and TUCKED_FIST overlap hand_jog's
#   FIST, OPEN_PALM and PISTOL: a teleop session uses this file alone.
# - workspace: paper is eq. 16-18's scale (1 mm of palm → 6.67 mm of tool), applied to the
#   palm's displacement since engaging; fit scales the Leap interaction box onto the arm's
#   reach instead (printed when the controller starts).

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
    description: the thumb held out (the teleop dead-man's switch)
    extended: [thumb]
    flicker: 60ms        # a thumb flag dropout of a few frames neither breaks nor counts

  TELEOP:
    kind: teleop
    description: the palm drives the tool, the grab the gripper, while CLUTCH is held
    hand: any
    arm: "{arm}"
    clutch: CLUTCH
    workspace: paper     # eq. 16-18's scale on the palm's displacement
    orientation: offset  # the hand's rotation since engaging, applied to the tool
    grace: 300ms         # a hand lost this long halts the arm
    grip: true
    dead_band: 0.05
    grip_rate: 100mm/s
    ttl: 100ms
    speed: 1.0

bindings:
  TUCKED_FIST: "STOP"
  CLUTCH: null           # the teleop machine engages on it
  TELEOP: null           # the teleop machine streams SERVO

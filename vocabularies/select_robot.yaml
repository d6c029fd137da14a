# Select a robot of a cell by reaching towards it, send it by pointing (issue 13):
# the multi-robot paper's gestures (../shared/papers/multi-robot-selection-reaching.md,
# §III.C, Fig. 3-4). Each robot's agent runs this vocabulary on its own sensor's frames,
# in that sensor's own frame (the sensor at the origin): no shared frame.
#
#   reach        an arm held out straight and still for 500 ms, the half-line from the
#                head through the hand passing within 1 m of this robot's sensor (the
#                sphere of Fig. 3; a sensor behind the person never counts). The agents
#                of the cell elect one robot: the smallest distance wins.
#   point_left   the left forearm pointing to the person's left, within 40 deg (the
#                paper's -40 deg < alpha < 40 deg), the arm straight and still, held 300 ms
#   point_right  the right forearm pointing to the person's right, the same
#
# Pointing is measured against the person's own shoulder line (reference: body), not the
# sensor's x axis as in the paper (reference: sensor): a person turned 15 deg from the
# sensor (towards the robot they mean, say) who points 20 deg forward of their side
# leaves the paper's cone. On tools/eval_selection.py's yardstick (60 trials, seed 5) the
# paper's axis missed 5 of 120 pointings, the shoulder line none: run it with
# --vocabulary on a copy of this file that says reference: sensor.
#
# The events carry the arm (side) and reach's recognizer the score the election uses;
# what they do is the cell agent's (select, send), so they bind to no command here.

vocabulary: select_robot
modality: body
layout: kinect_v2
defaults:
  release: 200ms
  grace: 300ms
  hold_period: 100ms

gestures:
  reach:
    kind: reach
    description: an extended arm held still, the head-hand half-line meeting this robot's sphere
    arm: any
    radius: 1m            # the paper's two robots 2 m apart have spheres that barely overlap
    extension: 0.8        # shoulder-hand distance over the arm's length: a straight arm
    min_raise: 45deg      # an arm hanging at the side is not reaching
    max_speed: 300mm/s    # held still
    hold: 500ms

  point_left:
    kind: point_side
    description: a forearm pointing to the person's left
    direction: left
    arm: same             # the paper's rule is per arm: the left arm points left
    within: 40deg
    reference: body       # the person's own left, whichever way they face
    max_speed: 400mm/s
    hold: 300ms

  point_right:
    kind: point_side
    description: a forearm pointing to the person's right
    direction: right
    arm: same
    within: 40deg
    reference: body
    max_speed: 400mm/s
    hold: 300ms

bindings:
  reach: null
  point_left: null
  point_right: null

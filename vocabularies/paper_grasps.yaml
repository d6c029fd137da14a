# The multi-Leap paper's hand poses (../shared/papers/multi-leapmotion-fusion.md, Tables 1
# and 2, Fig. 8), told apart by each finger's flexion theta_s (MCP + PIP + DIP, from the
# joint positions, never the SDK's extended flags) and where the palm faces, bound to the
# gripper. Made for the fused hand of two sensors (gesture-bridge controller --source
# bottom=... --source side=... --cell cell.yaml --vocabulary vocabularies/paper_grasps.yaml);
# one sensor works too, as badly as the paper's Table 2 says.
#
#   pose                 palm   gripper
#   OPEN_TOP / OPEN_SIDE top / side  open (locate: Table 1)
#   GRASP_TOP            top    close (grasp from the top)
#   SIDE_GRASP           side   close (grasp from the side)
#   PALM_UP_GRASP        up     close (the fist palm up)
#   PINCH_THUMB_RING     up     20 mm (a pinch)
#   the near misses      -      nothing: a hand between two poses is not taken for either
#   STOP_FIST            top    STOP (ours, not the paper's: a fist, palm down)
#
# Each range is the pose's theta_s as the performer forms it (gesture_bridge/sources/
# performer/paper_poses.py) +- 30 deg: the paper counts a gesture with one finger misread as
# misrecognized (Fig. 8a's thumb), and 30 deg is half the smallest difference between two
# poses' fingers that tells them apart (the side and half grasps' ring fingers, 63 deg), so
# no two poses of one palm class can match the same hand (the linter checks it).
# tools/eval_fusion.py's Table 2 recognizes with this file.
vocabulary: paper_grasps
modality: hand
defaults:
  hold: 200ms
  release: 150ms
  grace: 200ms

gestures:
  STOP_FIST:
    kind: hand_pose
    stop: true           # recognized in every mode and state, ahead of everything else
    description: "a fist, palm down: STOP (not one of the paper's poses; its grasps are rounder)"
    palm: top
    flexion:
      index:  [200deg, 290deg]
      middle: [200deg, 290deg]
      ring:   [200deg, 290deg]
      pinky:  [200deg, 290deg]

  OPEN_TOP:
    kind: hand_pose
    description: "Table 1, locating to the top: the open hand, palm down"
    palm: top
    flexion:
      thumb:  [-11deg, 49deg]
      index:  [-30deg, 30deg]
      middle: [-30deg, 30deg]
      ring:   [-30deg, 30deg]
      pinky:  [-30deg, 30deg]

  OPEN_SIDE:
    kind: hand_pose
    description: "Table 1, locating to the side: the open hand on its side"
    palm: side
    flexion:
      thumb:  [-11deg, 49deg]
      index:  [-30deg, 30deg]
      middle: [-30deg, 30deg]
      ring:   [-30deg, 30deg]
      pinky:  [-30deg, 30deg]

  GRASP_TOP:
    kind: hand_pose
    description: "Table 1, grasping from the top: the hand round a cup, palm down"
    palm: top
    flexion:
      thumb:  [58deg, 118deg]
      index:  [110deg, 170deg]
      middle: [112deg, 172deg]
      ring:   [115deg, 175deg]
      pinky:  [112deg, 172deg]

  SIDE_GRASP:
    kind: hand_pose
    description: "Tables 1 and 2, grasping from the side: the hand wrapping a cup (Fig. 8a)"
    palm: side
    flexion:
      thumb:  [58deg, 118deg]
      index:  [110deg, 170deg]
      middle: [112deg, 172deg]
      ring:   [115deg, 175deg]
      pinky:  [112deg, 172deg]

  PALM_UP_GRASP:
    kind: hand_pose
    description: "Table 2, fisting or grasping with the palm upward (Fig. 8b)"
    palm: up
    flexion:
      thumb:  [26deg, 86deg]
      index:  [210deg, 270deg]
      middle: [212deg, 272deg]
      ring:   [212deg, 272deg]
      pinky:  [208deg, 268deg]

  PINCH_THUMB_RING:
    kind: hand_pose
    description: "Table 2, pinching with the thumb and the ring finger, palm up (Fig. 8c)"
    palm: up
    flexion:
      thumb:  [34deg, 94deg]
      index:  [-30deg, 30deg]
      middle: [-30deg, 30deg]
      ring:   [150deg, 210deg]
      pinky:  [-30deg, 30deg]

  OPEN_UP:
    kind: hand_pose
    description: "a near miss: the open hand, palm up"
    palm: up
    flexion:
      thumb:  [-11deg, 49deg]
      index:  [-30deg, 30deg]
      middle: [-30deg, 30deg]
      ring:   [-30deg, 30deg]
      pinky:  [-30deg, 30deg]

  HALF_GRASP_SIDE:
    kind: hand_pose
    description: "a near miss: a half grasp, the hand on its side"
    palm: side
    flexion:
      thumb:  [8deg, 68deg]
      index:  [52deg, 112deg]
      middle: [52deg, 112deg]
      ring:   [52deg, 112deg]
      pinky:  [52deg, 112deg]

  HALF_GRASP_UP:
    kind: hand_pose
    description: "a near miss: a half grasp palm up (what one sensor makes of Fig. 8b)"
    palm: up
    flexion:
      thumb:  [8deg, 68deg]
      index:  [52deg, 112deg]
      middle: [52deg, 112deg]
      ring:   [52deg, 112deg]
      pinky:  [52deg, 112deg]

  PINCH_THUMB_INDEX:
    kind: hand_pose
    description: "a near miss: the thumb-index pinch, palm up"
    palm: up
    flexion:
      thumb:  [12deg, 72deg]
      index:  [105deg, 165deg]
      middle: [-30deg, 30deg]
      ring:   [-30deg, 30deg]
      pinky:  [-30deg, 30deg]

  PINCH_THUMB_MIDDLE:
    kind: hand_pose
    description: "a near miss: the thumb-middle pinch, palm up"
    palm: up
    flexion:
      thumb:  [12deg, 72deg]
      index:  [-30deg, 30deg]
      middle: [124deg, 184deg]
      ring:   [-30deg, 30deg]
      pinky:  [-30deg, 30deg]

bindings:
  STOP_FIST: "STOP"
  OPEN_TOP: "GRIP arm={arm} open"
  OPEN_SIDE: "GRIP arm={arm} open"
  GRASP_TOP: "GRIP arm={arm} close"
  SIDE_GRASP: "GRIP arm={arm} close"
  PALM_UP_GRASP: "GRIP arm={arm} close"
  PINCH_THUMB_RING: "GRIP arm={arm} width=0.02"
  OPEN_UP: null
  HALF_GRASP_SIDE: null
  HALF_GRASP_UP: null
  PINCH_THUMB_INDEX: null
  PINCH_THUMB_MIDDLE: null

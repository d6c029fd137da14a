# The whole demo: every body posture, then every hand gesture, each once.
# The stop gestures come at the end of their part (STOP ends the body part, FIST the
# hand part); a controller has to ENABLE the robot again after the body STOP.
# About 55 s of sensor time.
description: every body posture, then every hand gesture, each once
performer: {height: 1.75, seed: 3, layout: coco18}
steps:
  - gesture: idle, for: 1.0s
  - gesture: UP, for: 1.2s
  - gesture: idle, for: 0.6s
  - gesture: DOWN, for: 1.2s
  - gesture: idle, for: 0.6s
  - gesture: LEFT, for: 1.2s
  - gesture: idle, for: 0.6s
  - gesture: RIGHT, for: 1.2s
  - gesture: idle, for: 0.6s
  - gesture: FORWARD, for: 1.2s
  - gesture: idle, for: 0.6s
  - gesture: BACKWARD, for: 1.2s
  - gesture: idle, for: 0.6s
  - gesture: STOP, for: 1.0s
  - gesture: idle, for: 1.0s
  # the right hand goes over the hand sensor
  - gesture: idle, for: 1.0s, modality: hand
  - gesture: SWIPE_UP
  - gesture: idle, for: 0.6s
  - gesture: SWIPE_DOWN
  - gesture: idle, for: 0.6s
  - gesture: SWIPE_LEFT
  - gesture: idle, for: 0.6s
  - gesture: SWIPE_RIGHT
  - gesture: idle, for: 0.6s
  - gesture: SWIPE3_RIGHT
  - gesture: idle, for: 0.6s
  - gesture: SWIPE3_LEFT
  - gesture: idle, for: 0.6s
  - gesture: OPEN_PALM, for: 1.5s
  - gesture: idle, for: 0.6s
  - gesture: FIST, for: 0.8s
  - gesture: idle, for: 1.0s

# Teleoperation (vocabularies/teleop.yaml): the performer clutches (thumb and index out),
# traces a figure-eight, rolls the wrist, reaches, grasps and lifts, lets go of the clutch;
# then clutches again and takes the hand out of view (a lost hand halts the arm after the
# grace time). The palm stays under ~0.1 m/s so the fit map keeps the tool under the cap.
description: teleop phases (figure-eight, wrist roll, reach and grasp, hand lost)
performer: {seed: 4, hand: right, sensors: [hand]}
steps:
  - gesture: idle, for: 0.8s, modality: hand
  - gesture: clutch, for: 0.8s
  - gesture: figure_eight, for: 6s
  - gesture: wrist_roll, for: 3s
  - gesture: reach_grasp, for: 4s
  - gesture: unclutch, for: 0.8s
  - gesture: idle, for: 1.0s
  - gesture: clutch, for: 0.8s
  - gesture: away, for: 1.5s

# Rethink Baxter: two 7-DoF arms with electric parallel grippers (example-robot-data).
# Units: metres, seconds, radians. Frames: base = Baxter's "base" link (torso origin,
# x forward, y to the robot's left, z up).
name: baxter
model:
  description: baxter_description
  urdf: urdf/baxter.urdf
base_frame: base

# Drive vector order = node_id order: left arm 11-17, left gripper 18-19,
# right arm 21-27, right gripper 28-29.
arms:
  left:
    tool_frame: left_gripper
    joints:
      - {name: left_s0, node_id: 11}
      - {name: left_s1, node_id: 12}
      - {name: left_e0, node_id: 13}
      - {name: left_e1, node_id: 14}
      - {name: left_w0, node_id: 15}
      - {name: left_w1, node_id: 16}
      - {name: left_w2, node_id: 17}
  right:
    tool_frame: right_gripper
    joints:
      - {name: right_s0, node_id: 21}
      - {name: right_s1, node_id: 22}
      - {name: right_e0, node_id: 23}
      - {name: right_e1, node_id: 24}
      - {name: right_w0, node_id: 25}
      - {name: right_w1, node_id: 26}
      - {name: right_w2, node_id: 27}

grippers:
  left:
    joints:
      - {name: l_gripper_l_finger_joint, node_id: 18}
      - {name: l_gripper_r_finger_joint, node_id: 19}
    open: [0.020833, -0.020833]     # m, the URDF's finger travel
    closed: [0.0, 0.0]
  right:
    joints:
      - {name: r_gripper_l_finger_joint, node_id: 28}
      - {name: r_gripper_r_finger_joint, node_id: 29}
    open: [0.020833, -0.020833]
    closed: [0.0, 0.0]

# Grippers pointing straight down 10 cm above the table, tool x = base x, at
# (0.60, +-0.30, -0.15) m; every joint >= 0.6 rad inside its limits, kappa = 8.6.
# The right arm mirrors the left (s0, e0, w0, w2 change sign).
home:
  head_pan: 0.0
  left_s0: 0.2168
  left_s1: 0.3133
  left_e0: -1.4162
  left_e1: 1.7746
  left_w0: 1.9099
  left_w1: 1.4896
  left_w2: 2.3308
  right_s0: -0.2168
  right_s1: 0.3133
  right_e0: 1.4162
  right_e1: 1.7746
  right_w0: -1.9099
  right_w1: 1.4896
  right_w2: -2.3308
  l_gripper_l_finger_joint: 0.020833
  l_gripper_r_finger_joint: -0.020833
  r_gripper_l_finger_joint: 0.020833
  r_gripper_r_finger_joint: -0.020833

# At 100 % speed override. Joint velocities are the URDF's (1.5 rad/s shoulder and
# elbow, 4 rad/s wrist) unless overridden under joint_velocity.
limits:
  joint_position_margin: 0.1        # rad
  joint_velocity: {}                # rad/s, per joint
  joint_acceleration:               # rad/s² (m/s² for the fingers)
    default: 4.0
    left_w0: 8.0
    left_w1: 8.0
    left_w2: 8.0
    right_w0: 8.0
    right_w1: 8.0
    right_w2: 8.0
  max_linear_speed: 0.25            # m/s at the TCP: ISO 10218-1 reduced speed
  max_angular_speed: 1.0            # rad/s about the TCP
  linear_acceleration: 1.0          # m/s², Cartesian ramps
  angular_acceleration: 4.0         # rad/s²
  halt_distance: 0.05               # m, HALT (category 2) stopping distance at the TCP

singularity:                        # on kappa = sigma_max / sigma_min of the 6x7 Jacobian
  decelerate: 17.0                  # MoveIt Servo lower_singularity_threshold
  halt: 30.0                        # MoveIt Servo hard_stop_singularity_threshold
  damping: 0.05
  damping_onset: 0.04

servo_rate_hz: 500
default_speed_override: 0.20        # the body-gesture paper programs at 20 %
default_jog_ttl: 0.1                # s, hold-to-run refresh period (MoveIt Servo timeout)

user_frames:
  # Table in front of the robot: origin on the table top 0.25 m below the base origin,
  # x along the table's long edge (the robot's left), y toward the robot, z up.
  table:
    xyz: [0.60, 0.0, -0.25]
    quat: [0.0, 0.0, 0.7071067811865476, 0.7071067811865476]
  # Workpiece (the dashboard) in front of the grippers: x, the insertion axis, points
  # back toward the robot (BI_INSERT is the BACKWARD gesture of Table 1), z up.
  dashboard:
    xyz: [0.80, 0.0, -0.20]
    quat: [0.0, 0.0, 1.0, 0.0]

drives:
  following_error_window: 0.1       # rad (m for the fingers): EMCY beyond it
  lag_time_constant: 0.01           # s, first-order lag of the simulated drives
  # SDO bring-up at start (decoder/can/bringup.py): each drive's identity is checked
  # against an EDS (eds: PATH relative to this file; absent: the shipped simulated drive's,
  # decoder/can/gesture_bridge_drive.eds), then mode 8, PDO mappings, heartbeat are written.
  heartbeat_ms: 100                 # producer heartbeat 0x1017, ms; lost after 3 periods
  sdo_timeout: 0.3                  # s to wait for each SDO response

# Task primitives (issue 4, the dashboard assembly of the body-gesture paper, Table 1).
# Baxter has no torso joint: ROTATE turns both grippers about the vertical line through
# their midpoint (pivot: midpoint), keeping their relative pose.
primitives:
  approach:  {axis: [0, 0, -1], distance: 0.06, speed: 1.0}    # BI_APPROACH, base frame
  move_away: {axis: [0, 0, 1], distance: 0.06, speed: 1.0}     # BI_MOVE_AWAY
  insert:    {frame: dashboard, axis: [1, 0, 0], distance: 0.04, speed: 0.4}   # BI_INSERT
  extract:   {frame: dashboard, axis: [-1, 0, 0], distance: 0.04, speed: 0.4}  # BI_EXTRACT
  rotate:    {angle: 0.3491, pivot: midpoint, speed: 1.0}      # ROTATE: 20°, left = +z
  grip:      {speed: 1.0}                                      # fraction of finger speed

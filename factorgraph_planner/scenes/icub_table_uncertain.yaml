name: icub_table_uncertain
description: >
  The seed scene with the table's height uncertain (1 cm standard deviation in z, as a
  depth camera's plane fit might leave it) and a risk-aware plan: the probability that the
  arm touches the table anywhere along the reach is kept at most 1 %.
robot:
  model: iCubGazeboV2_5
  end_effector: l_hand
  joints: [torso_pitch, torso_roll, torso_yaw, l_shoulder_pitch, l_shoulder_roll,
           l_shoulder_yaw, l_elbow, l_wrist_prosup, l_wrist_pitch, l_wrist_yaw]
  start: [0, 0, 0, -0.5, 0.25, 0, 0.45, 0, 0, 0]
  fixed: {}
  velocity_limit: 1.0
target:
  position: [-0.38, -0.14, 0.15]
  tolerance: 0.01
obstacles:
  - {name: table, type: box, size: [0.50, 0.90, 0.03], position: [-0.40, 0.0, 0.075], rpy: [0, 0, 0],
     position_std: [0.0, 0.0, 0.01]}
planning:
  duration: 6.0
  steps: 600
  clearance: 0.01
  prior: constant_acceleration
  collision_risk: 0.01

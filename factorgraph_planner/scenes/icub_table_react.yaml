name: icub_table_react
description: >
  The seed's table reach with something changing mid-reach: half a second in, a 5 cm box
  appears on the last part of the planned path (where the hand is planned to be at 5 s).
  `fgplan react scenes/icub_table_react.yaml` runs it in PyBullet: the iSAM2 update is
  switched in 0.5 s after the event, and the robot goes around the box without stopping.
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
  - {name: table, type: box, size: [0.50, 0.90, 0.03], position: [-0.40, 0.0, 0.075], rpy: [0, 0, 0]}
planning:
  duration: 6.0
  steps: 600
  clearance: 0.01
  # the constant-velocity prior: its updates verify every drop scenario at 3.7 ms median,
  # the jerk prior's 19 of 20 at 6.5 ms (BENCHMARKS.md, "Incremental replanning")
  prior: constant_velocity
events:
  - {t: 0.5, add: {name: falling_box, type: box, size: [0.05, 0.05, 0.05], position: [-0.257, -0.265, 0.211]}}

name: icub_board_reach
description: >
  A Fig. 7-like variant of the table reach: a vertical board stands on the table beside
  the target, across the path the hand takes in the table reach (it swings out and comes
  in from the side), so the hand must come in from the front instead.
robot:
  model: iCubGazeboV2_5
  end_effector: l_hand
  joints: [torso_pitch, torso_roll, torso_yaw, l_shoulder_pitch, l_shoulder_roll,
           l_shoulder_yaw, l_elbow, l_wrist_prosup, l_wrist_pitch, l_wrist_yaw]
  start: [0, 0, 0, -0.5, 0.25, 0, 0.45, 0, 0, 0]
  fixed: {r_shoulder_roll: 0.35, r_elbow: 0.6}   # the idle right arm away from the hip
  velocity_limit: 1.0
target:
  position: [-0.38, -0.14, 0.15]
  tolerance: 0.01
obstacles:
  - {name: table, type: box, size: [0.50, 0.90, 0.03], position: [-0.40, 0.0, 0.075], rpy: [0, 0, 0]}
  - {name: board, type: box, size: [0.15, 0.02, 0.15], position: [-0.375, -0.25, 0.165], rpy: [0, 0, 0]}
planning:
  duration: 6.0
  steps: 600
  clearance: 0.01

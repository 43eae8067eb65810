name: icub_table_top_approach
description: >
  A grasp's approach from above on the seed target: the reach (6 s) ends at rest at the
  pre-grasp point 6 cm above the target, the left palm down (its normal, -y of the l_hand
  frame, within 10 deg of straight down); in 1.5 s more the hand moves down the straight
  line to the target, within 1 cm of it, the palm staying down.
robot:
  model: iCubGazeboV2_5
  end_effector: l_hand
  joints: [torso_pitch, torso_roll, torso_yaw, l_shoulder_pitch, l_shoulder_roll,
           l_shoulder_yaw, l_elbow, l_wrist_prosup, l_wrist_pitch, l_wrist_yaw]
  start: [0, 0, 0, -0.5, 0.25, 0, 0.45, 0, 0, 0]
  fixed: {}
  velocity_limit: 1.0
  approach_axis: [0, -1, 0]  # out of the left palm, in the l_hand frame
target:
  position: [-0.38, -0.14, 0.15]
  tolerance: 0.01
  approach: [0, 0, -1]
  approach_tolerance_deg: 10
  approach_distance: 0.06  # the pre-grasp point 6 cm above the target
  approach_duration: 1.5  # after the reach: down the line
  approach_line_tolerance: 0.01
obstacles:
  - {name: table, type: box, size: [0.50, 0.90, 0.03], position: [-0.40, 0.0, 0.075], rpy: [0, 0, 0]}
planning:
  duration: 6.0
  steps: 600
  clearance: 0.01
  prior: constant_acceleration

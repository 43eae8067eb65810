name: icub_grasp_can
description: >
  The iCub's left hand grasps a can standing on the table (the grasp issue's example): a
  100 g cylinder, 3 cm in radius and 10 cm tall. `fgplan grasp` chooses a grasp from above,
  plans the reach to 6 cm above it and the straight approach, closes the mk3 hand's fingers
  in PyBullet and lifts the can 10 cm.
robot:
  model: iCubGazeboV2_5
  end_effector: l_hand
  joints: [torso_pitch, torso_roll, torso_yaw, l_shoulder_pitch, l_shoulder_roll,
           l_shoulder_yaw, l_elbow, l_wrist_prosup, l_wrist_pitch, l_wrist_yaw]
  start: [0, 0, 0, -0.5, 0.25, 0, 0.45, 0, 0, 0]
  fixed: {}
  velocity_limit: 1.0
target:
  object: can
obstacles:
  - {name: table, type: box, size: [0.50, 0.90, 0.03], position: [-0.40, 0.0, 0.075]}
  - {name: can, type: cylinder, radius: 0.03, length: 0.10, position: [-0.35, -0.12, 0.14], mass: 0.1}
planning:
  duration: 6.0
  steps: 600
  clearance: 0.01
  prior: constant_acceleration

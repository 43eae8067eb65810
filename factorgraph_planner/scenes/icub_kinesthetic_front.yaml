name: icub_kinesthetic_front
description: >
  Reach of the kinesthetic demonstrations on the real iCub (base to front goal).
  Start: the joint configuration (IK) whose palm is 1.8 mm from the demonstrations'
  mean start [-0.177, -0.182, -0.125]; target: their mean end. Demonstrations:
  $FGP_DATA_DIR/icub_kinesthetic_demos.
robot:
  model: iCubGazeboV2_5
  end_effector: l_hand_dh_frame
  joints: [torso_pitch, torso_roll, torso_yaw, l_shoulder_pitch, l_shoulder_roll,
           l_shoulder_yaw, l_elbow, l_wrist_prosup, l_wrist_pitch, l_wrist_yaw]
  start: [0.2407, 0.1065, -0.3222, -0.2737, 0.4106, 0.3816, 0.9514, 0.0292, 0.0531, 0.0724]
  fixed: {r_shoulder_roll: 0.35, r_elbow: 0.6}   # the idle right arm away from the hip
  velocity_limit: 1.0
target:
  position: [-0.2727, -0.1974, 0.1343]
  tolerance: 0.01
obstacles: []
planning:
  duration: 6.0
  steps: 300
  clearance: 0.01

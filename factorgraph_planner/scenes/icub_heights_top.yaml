name: icub_heights_top
description: >
  Reach to the top target of the haptic-stylus demonstrations (Dermy et al. 2017).
  Start: the joint configuration (IK) whose palm is 2.3 mm from the demonstrations'
  mean start [-0.268, -0.097, 0.051]; target: their mean end. Demonstrations:
  $FGP_DATA_DIR/icub_reach_demos/top.
robot:
  model: iCubGazeboV2_5
  end_effector: l_hand_dh_frame
  joints: [torso_pitch, torso_roll, torso_yaw, l_shoulder_pitch, l_shoulder_roll,
           l_shoulder_yaw, l_elbow, l_wrist_prosup, l_wrist_pitch, l_wrist_yaw]
  start: [-0.0595, 0.0068, -0.1731, -0.4685, 0.3189, 0.4445, 1.2188, -0.0082, 0.0916, -0.0136]
  fixed: {r_shoulder_roll: 0.35, r_elbow: 0.6}   # the idle right arm away from the hip
  velocity_limit: 1.0
target:
  position: [-0.31, -0.0936, 0.2686]
  tolerance: 0.01
obstacles: []
planning:
  duration: 3.0
  steps: 300
  clearance: 0.01
  # the constant-velocity prior: the imitation and inverse-planning figures of the people's
  # reaches were made with it (the jerk prior's: BENCHMARKS.md, issue 28, "the jerk prior is the default")
  prior: constant_velocity

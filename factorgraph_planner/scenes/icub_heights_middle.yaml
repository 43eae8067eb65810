name: icub_heights_middle
description: >
  Reach to the middle target of the haptic-stylus demonstrations (Dermy et al. 2017).
  Start: the joint configuration (IK) whose palm is 2.3 mm from the demonstrations'
  mean start [-0.266, -0.097, 0.05]; target: their mean end. Demonstrations:
  $FGP_DATA_DIR/icub_reach_demos/middle.
robot:
  model: iCubGazeboV2_5
  end_effector: l_hand_dh_frame
  joints: [torso_pitch, torso_roll, torso_yaw, l_shoulder_pitch, l_shoulder_roll,
           l_shoulder_yaw, l_elbow, l_wrist_prosup, l_wrist_pitch, l_wrist_yaw]
  start: [-0.0618, 0.0054, -0.1763, -0.4616, 0.3175, 0.4485, 1.2203, -0.0085, 0.094, -0.0142]
  fixed: {r_shoulder_roll: 0.35, r_elbow: 0.6}   # the idle right arm away from the hip
  velocity_limit: 1.0
target:
  position: [-0.3177, -0.0967, 0.195]
  tolerance: 0.01
obstacles: []
planning:
  duration: 3.0
  steps: 300
  clearance: 0.01
  # the constant-velocity prior: the imitation and inverse-planning figures of the people's
  # reaches were made with it (the jerk prior's: BENCHMARKS.md, issue 28, "the jerk prior is the default")
  prior: constant_velocity

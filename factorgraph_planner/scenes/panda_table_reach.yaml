name: panda_table_reach
description: >
  A Franka Panda (example-robot-data's description) reaches from its ready pose to a point
  above a table, past a box standing on it.
robot:
  description: panda
  end_effector: panda_hand
  joints: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6, panda_joint7]
  start: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
  fixed: {panda_finger_joint1: 0.02, panda_finger_joint2: 0.02}
  root_height: 0.0
target:
  position: [0.5, 0.3, 0.3]
  tolerance: 0.01
obstacles:
  - {name: table, type: box, size: [0.4, 0.9, 0.03], position: [0.55, 0.0, 0.1]}
  - {name: box, type: box, size: [0.08, 0.08, 0.2], position: [0.45, 0.12, 0.215]}
planning:
  duration: 4.0
  clearance: 0.01

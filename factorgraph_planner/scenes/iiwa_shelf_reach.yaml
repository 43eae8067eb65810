name: iiwa_shelf_reach
description: >
  A KUKA LBR iiwa (pybullet_data's description) reaches into a shelf: between two boards,
  in front of its back wall.
robot:
  description: iiwa
  end_effector: lbr_iiwa_link_7
  joints: [lbr_iiwa_joint_1, lbr_iiwa_joint_2, lbr_iiwa_joint_3, lbr_iiwa_joint_4, lbr_iiwa_joint_5,
           lbr_iiwa_joint_6, lbr_iiwa_joint_7]
  start: [1.2, 0.4, 0.0, -1.4, 0.0, 0.9, 0.0]
  velocity_limit: 1.5
  root_height: 0.0
target:
  position: [0.62, 0.0, 0.42]
  tolerance: 0.01
obstacles:
  - {name: lower_board, type: box, size: [0.3, 0.7, 0.02], position: [0.7, 0.0, 0.25]}
  - {name: upper_board, type: box, size: [0.3, 0.7, 0.02], position: [0.7, 0.0, 0.6]}
  - {name: back_wall, type: box, size: [0.02, 0.7, 0.6], position: [0.86, 0.0, 0.45]}
planning:
  duration: 4.0
  clearance: 0.01

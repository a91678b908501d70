name: dual_arm
embodiment: dual_arm
world: team
description: >
  Fixed dual-arm manipulator beside the drawer I3. Picks items from the drawer with either arm and completes handovers
  by placing the held item into a transporter's basket. End-effector positions in the robot's base frame; each hand's
  `holding` is 1 while it holds an item.
fps: 10
horizon: 20
state:
  names: [left_x, left_y, left_z, left_grip, left_holding, right_x, right_y, right_z, right_grip, right_holding]
action:
  names: [left_dx, left_dy, left_dz, left_dgrip, right_dx, right_dy, right_dz, right_dgrip]
context:
  - name: items
    size: 60
    description: six item slots of I3 as perceived by its camera, each (x, y, z, appearance[6], present)
  - name: handover_partner
    size: 3
    description: basket position of a waiting transporter in the base frame (x, y, present)
  - name: held_item
    size: 7
    description: appearance of the item in either gripper (appearance[6], present)

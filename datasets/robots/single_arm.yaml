name: single_arm
embodiment: fixed_arm
world: team
description: >
  Fixed single arm beside the table I2. Picks the items on I2 and completes handovers into a transporter's basket.
  End-effector position in its base frame; `holding` is 1 while an item is in the gripper.
fps: 10
horizon: 20
state:
  names: [ee_x, ee_y, ee_z, grip, holding]
action:
  names: [dx, dy, dz, dgrip]
context:
  - name: items
    size: 30
    description: three item slots of I2 as perceived by its camera, each (x, y, z, appearance[6], present)
  - name: handover_partner
    size: 3
    description: basket position of a waiting transporter in the base frame (x, y, present)
  - name: held_item
    size: 7
    description: appearance of the item in its gripper (appearance[6], present)

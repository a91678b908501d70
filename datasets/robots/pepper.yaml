name: pepper
embodiment: mobile_manipulator
world: team
description: >
  SoftBank Pepper: a wheeled base with one arm, kept to the floor around table I1 and the delivery points. Picks the
  items on I1 and delivers them to D1 or D2 by driving there with the item in hand. Hand position in the body frame;
  `holding` is 1 while an item is in the hand.
fps: 10
horizon: 20
state:
  names: [x, y, theta, hand_x, hand_y, hand_z, grip, holding]
action:
  names: [v, omega, hand_dx, hand_dy, hand_dz, dgrip]
context:
  - name: items
    size: 30
    description: three item slots of I1 as perceived by its head camera in its body frame, each (x, y, z, appearance[6], present)
  - name: held_item
    size: 7
    description: appearance of the item in its hand (appearance[6], present)

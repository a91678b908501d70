name: pepper
embodiment: mobile_manipulator
world: team
description: >
  SoftBank Pepper: an omnidirectional base with an arm. Reaches the table I1, picks its items and delivers them to D1
  or D2 by driving there with the item in hand. Also receives handovers.
fps: 10
horizon: 20
state:
  names: [x, y, theta, hand_x, hand_y, hand_z, grip]
action:
  names: [v, omega, hand_dx, hand_dy, hand_dz, dgrip]
context:
  - name: items
    size: 30
    description: three item slots as perceived by its head camera, each (x, y, z, appearance[6], present)

name: spark
embodiment: wheeled_transporter
world: team
description: >
  Differential-drive transporter with a basket and no arm. Drives next to an arm holding an item to prepare a handover
  and delivers the basket's content to D1 or D2. Cannot pick anything itself. `basket_load` is 1 while the basket
  holds an item.
fps: 10
horizon: 20
state:
  names: [x, y, theta, basket_load]
action:
  names: [v, omega]
context:
  - name: handover_partners
    size: 6
    description: the Single-Arm's and the Dual-Arm's handover spots in the body frame, each (x, y, arm holding an item)
  - name: basket_item
    size: 7
    description: appearance of the item in its basket (appearance[6], present)

name: diablo
embodiment: carrier_biped
world: team
description: >
  DirectDrive Diablo: a wheel-legged robot whose body (and camera) height can be adjusted, carrying a basket.
  Monitors M1-M4, drives next to an arm to prepare a handover, and delivers to D1 or D2. `basket_load` is 1 while the
  basket holds an item.
fps: 10
horizon: 20
state:
  names: [x, y, theta, height, basket_load]
action:
  names: [v, omega, dheight]
context:
  - name: handover_partners
    size: 6
    description: the Single-Arm's and the Dual-Arm's handover spots in the body frame, each (x, y, arm holding an item)
  - name: basket_item
    size: 7
    description: appearance of the item in its basket (appearance[6], present)

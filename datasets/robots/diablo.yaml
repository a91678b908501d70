name: diablo
embodiment: wheeled_biped
world: team
description: >
  DirectDrive Diablo: a wheel-legged robot whose body height can be adjusted. Monitors M1-M4, drives to an arm to
  prepare a handover, and delivers to D1 or D2.
fps: 10
horizon: 20
state:
  names: [x, y, theta, height, basket_load]
action:
  names: [v, omega, dheight]
context: []

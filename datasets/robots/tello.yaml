name: tello
embodiment: drone
world: team
description: >
  DJI Tello quadrotor of the demonstrator team. Flies over the whole floor and hovers facing one of the monitoring
  points M1-M4. Velocity-commanded in the world frame.
fps: 10
horizon: 20
state:
  names: [x, y, z, yaw]
action:
  names: [vx, vy, vz, yaw_rate]
context: []

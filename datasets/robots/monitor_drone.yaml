name: monitor_drone
embodiment: drone
world: monitoring
description: >
  Quadrotor in the monitoring simulation. Sees the blue box from above and the red box under the table from a low
  hover beside it.
fps: 10
horizon: 20
state:
  names: [x, y, z, yaw]
action:
  names: [vx, vy, vz, yaw_rate]
context:
  - name: targets
    size: 6
    description: the two boxes in the robot frame, each (x, y, z)

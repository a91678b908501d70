name: monitor_carter
embodiment: wheeled_base
world: monitoring
description: >
  NVIDIA Carter, a low differential-drive base. Its camera sits below the table top, so it only sees the red box under
  the table.
fps: 10
horizon: 20
state:
  names: [x, y, theta]
action:
  names: [v, omega]
context:
  - name: targets
    size: 6
    description: the two boxes in the robot frame, each (x, y, z)

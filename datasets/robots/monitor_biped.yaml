name: monitor_biped
embodiment: wheeled_biped
world: monitoring
description: >
  Height-adjustable wheeled biped in the monitoring simulation. Sees the blue box when standing tall and the red box
  when crouching.
fps: 10
horizon: 20
state:
  names: [x, y, theta, height]
action:
  names: [v, omega, dheight]
context:
  - name: targets
    size: 6
    description: the two boxes in the robot frame, each (x, y, z)

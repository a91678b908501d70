name: monitor_pepper
embodiment: mobile_manipulator
world: monitoring
description: >
  Pepper in the monitoring simulation. Its head camera is high and cannot tilt far enough down to see under the
  table, so it can only monitor the blue box on the table.
fps: 10
horizon: 20
state:
  names: [x, y, theta, head_pitch]
action:
  names: [v, omega, head_pitch_rate]
context:
  - name: targets
    size: 6
    description: the two boxes in the robot frame, each (x, y, z)

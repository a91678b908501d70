name: cuboat
embodiment: boat
world: team
description: >
  Differential-thrust surface vessel confined to the water pool. From the pool it can point its camera at the monitoring
  points M1 and M2 that lie along the pool's edge.
fps: 10
horizon: 20
state:
  names: [x, y, heading]
action:
  names: [thrust_left, thrust_right]
context: []

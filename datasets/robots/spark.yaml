name: spark
embodiment: wheeled_transporter
world: team
description: >
  Small differential-drive transporter with a basket. Drives to an arm to prepare a handover and delivers the basket's
  content to D1 or D2. Cannot pick anything itself.
fps: 10
horizon: 20
state:
  names: [x, y, theta, basket_load]
action:
  names: [v, omega]
context: []

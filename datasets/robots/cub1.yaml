name: cub1
embodiment: fixed_wing
description: >
  CogniPilot Cub, a small RC fixed-wing aircraft flown in a Qualisys motion-capture hall. State is the motion-capture
  pose of the airframe (position in metres, orientation quaternion, frame `qualisys`); the action is the five RC stick
  channels as read from the serial receiver, mapped from PWM microseconds to [-1, 1] by (pwm - 1500) / 500. The RC
  stream is the slowest (~9.8 Hz), so the grid runs at 10 fps; a horizon of 20 frames is 2 s of flight.
fps: 10
horizon: 20
state:
  names: [x, y, z, qx, qy, qz, qw]
action:
  names: [rc_1, rc_2, rc_3, rc_4, rc_5]
context: []

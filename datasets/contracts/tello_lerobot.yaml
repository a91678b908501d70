# An existing LeRobot v3 dataset of a quadrotor whose state vector is ordered differently (and has extra entries):
# values are picked by the source feature's names, never by position, and the source's task strings become labels.
robot: tello
source: lerobot
default_task: "fly the tello"
state:
  - {name: x, field: "observation.state[name=pos_x]"}
  - {name: y, field: "observation.state[name=pos_y]"}
  - {name: z, field: "observation.state[name=pos_z]"}
  - {name: yaw, field: "observation.state[name=heading]"}
action:
  - {name: vx, field: "action[name=vel_x]"}
  - {name: vy, field: "action[name=vel_y]"}
  - {name: vz, field: "action[name=vel_z]"}
  - {name: yaw_rate, field: "action[name=heading_rate]"}

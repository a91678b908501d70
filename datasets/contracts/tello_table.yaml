# A flight log table (CSV or Parquet) of the Tello drone: one row per sample, `flight` says which flight a row is
# from, `t` is seconds since that flight began. Rows at any rate are put onto the spec's 10 fps grid (last row at or
# before each tick, within 0.25 s).
robot: tello
source: table
episode_column: flight
time_column: t
default_task: "fly the tello"
alignment:
  tolerance_s: 0.25
  max_gap_s: 0.5
state:
  - {name: x, field: pos_x}
  - {name: y, field: pos_y}
  - {name: z, field: pos_z}
  - {name: yaw, field: yaw_deg, scale: 0.017453292519943295}   # degrees -> radians
action:
  - {name: vx, field: cmd_vx}
  - {name: vy, field: cmd_vy}
  - {name: vz, field: cmd_vz}
  - {name: yaw_rate, field: cmd_yaw_rate}

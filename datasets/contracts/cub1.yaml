# The real flight recording (../shared/data/mcap/cub_stabilize_2025_11_13.mcap) onto the cub1 robot spec.
# Pose samples carry a motion-capture header stamp; the RC topic has no header, so it uses the recorder's log time.
# Both come from the same machine clock (header stamps sit within 1 ms of log time), so the two bases are one domain.
robot: cub1
source: mcap
fps: 10
default_task: "stabilised flight of the cub fixed-wing aircraft"
topics:
  /cub1/pose:
    type: geometry_msgs/msg/PoseStamped
    time_base: header
    tolerance_s: 0.2     # mocap runs at ~100 Hz; its longest dropout in this file is 168 ms
  /cub1/joy_serial_status:
    type: std_msgs/msg/UInt16MultiArray
    time_base: log
    tolerance_s: 0.25    # ~9.8 Hz with occasional 200 ms intervals
alignment:
  max_gap_s: 0.5
segmentation:
  mode: file
state:
  - {name: x, topic: /cub1/pose, field: pose.position.x}
  - {name: y, topic: /cub1/pose, field: pose.position.y}
  - {name: z, topic: /cub1/pose, field: pose.position.z}
  - {name: qx, topic: /cub1/pose, field: pose.orientation.x}
  - {name: qy, topic: /cub1/pose, field: pose.orientation.y}
  - {name: qz, topic: /cub1/pose, field: pose.orientation.z}
  - {name: qw, topic: /cub1/pose, field: pose.orientation.w}
action:
  - {name: rc_1, topic: /cub1/joy_serial_status, field: "data[0]", scale: 0.002, offset: -3.0}
  - {name: rc_2, topic: /cub1/joy_serial_status, field: "data[1]", scale: 0.002, offset: -3.0}
  - {name: rc_3, topic: /cub1/joy_serial_status, field: "data[2]", scale: 0.002, offset: -3.0}
  - {name: rc_4, topic: /cub1/joy_serial_status, field: "data[3]", scale: 0.002, offset: -3.0}
  - {name: rc_5, topic: /cub1/joy_serial_status, field: "data[4]", scale: 0.002, offset: -3.0}

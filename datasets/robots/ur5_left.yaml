name: ur5_left
embodiment: fixed_arm
world: picking
description: >
  Universal Robots UR5 of the picking simulation, with the left camera viewpoint over its own table. Same kinematics
  as the other two UR5s; its own item list.
fps: 10
horizon: 20
state:
  names: [shoulder_pan, shoulder_lift, elbow, wrist_1, wrist_2, wrist_3, gripper]
action:
  names: [shoulder_pan_vel, shoulder_lift_vel, elbow_vel, wrist_1_vel, wrist_2_vel, wrist_3_vel, gripper_cmd]
context:
  - name: items
    size: 40
    description: four item slots as seen by its camera, each (x, y, yaw, appearance[6], present)

# The monitoring simulation (the paper's Fig. 4): four robots watch two boxes, a blue one on a table and a red one
# under it. The table's top and skirt (z 0.2-0.8 m) block line of sight, so what each robot can see follows from its
# camera height, tilt range and sight range: Pepper's head camera is too high and cannot tilt far enough to look under
# the skirt (blue only), Carter's is too low to see over the table top (red only), the Drone and the Wheeled Biped can
# change height and see either. Task shares follow the paper: Pepper 100/0, Drone 90/10, Biped 10/90, Carter 0/100.
name: monitoring
kind: monitoring
description: Four robots monitor a blue box on a table and a red box under it.
floor: [-4.0, -4.0, 4.0, 4.0]
ceiling: 2.5
hold_frames: 5
noise: {sensor: 1.0, actuator: 1.0, actuator_std: 0.03}
# Chosen motions run through a trajectory-tracking driver, as in the team world (`Driver` in world_file.py).
driver: {tracking_gain: 0.5}
obstacles:
  - {name: table, rect: [-0.6, -0.4, 0.6, 0.4], z: [0.2, 0.8]}
targets:
  blue_box: {position: [0.0, 0.0, 0.875], size: 0.15}
  red_box: {position: [0.0, 0.0, 0.08], size: 0.15}
robots:
  monitor_pepper:
    embodiment: head_camera_base
    params: {max_speed: 1.5, max_turn_rate: 2.5, max_pitch_rate: 1.5, min_pitch: -0.2, max_pitch: 0.1}
    sight: {range: 2.6, fov: 0.55, height: 1.15}
    camera: {yaw: 0.0, offset: [0.05, 0.0, 1.15], position_noise: 0.01}
    radius: 0.3
    home: {head_pitch: [-0.1, 0.1]}
    tasks: [{phase: monitoring, targets: [blue_box, red_box], weights: [1.0, 0.0]}]
  monitor_drone:
    embodiment: drone
    params: {max_speed: 3.0, max_climb: 1.5, max_yaw_rate: 3.0}
    sight: {range: 2.6, fov: 0.6, height: 0.0, pitch: 0.3, vfov: 0.55}
    camera: {yaw: 0.0, offset: [0.05, 0.0, 0.0], position_noise: 0.015}
    radius: 0.15
    home: {z: [0.8, 1.6]}
    tasks: [{phase: monitoring, targets: [blue_box, red_box], weights: [0.9, 0.1]}]
  monitor_carter:
    embodiment: wheeled_base
    params: {max_speed: 2.0, max_turn_rate: 3.0}
    sight: {range: 2.5, fov: 0.6, height: 0.3}
    camera: {yaw: 0.0, offset: [0.2, 0.0, 0.3], position_noise: 0.01}
    radius: 0.3
    tasks: [{phase: monitoring, targets: [blue_box, red_box], weights: [0.0, 1.0]}]
  monitor_biped:
    embodiment: wheeled_biped
    params: {max_speed: 2.0, max_turn_rate: 3.0, max_height_rate: 0.8, min_height: 0.3, max_height: 1.0}
    sight: {range: 2.6, fov: 0.55, height: 0.15, pitch: 0.1}
    camera: {yaw: 0.0, offset: [0.1, 0.0, 0.15], position_noise: 0.012}
    radius: 0.25
    home: {height: [0.5, 0.8]}
    tasks: [{phase: monitoring, targets: [blue_box, red_box], weights: [0.1, 0.9]}]

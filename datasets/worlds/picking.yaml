# The item-picking simulation (the paper's Fig. 5): three UR5 arms with the same kinematics (the published UR5 DH
# parameters) but different camera viewpoints, each picking from its own item list. Every episode places four items
# from the arm's list at random positions and orientations on the table in front of it (base frame, metres).
# A grasp needs the gripper pointing down, closing within 3 cm of the item's grasp point, its jaws across the item
# (two-fold symmetric yaw), and the item lifted 5 cm with the gripper still closed.
name: picking
kind: picking
description: Three UR5 arms pick one of four items placed on the table in front of them.
noise: {sensor: 1.0, actuator: 1.0, actuator_std: 0.01}
# Chosen motions run through a trajectory-tracking driver, as in the team world (`Driver` in world_file.py).
driver: {tracking_gain: 0.5}
table: {x: [-0.62, -0.32], y: [-0.3, 0.3], surface_z: 0.0, grasp_height: 0.04, items_per_episode: 4,
        min_separation: 0.11}
robots:
  ur5_left:
    embodiment: ur5
    camera: {yaw: 0.6, offset: [-0.9, 0.5, 0.0], scale: 1.1, appearance_mix: 0.3, position_noise: 0.004}
    items: [natural_wood_block, red_wood_block, white_paper_cup, red_plastic_cup, yellow_glue_gun, yellow_tape,
            black_tape, red_paint_can, white_paint_can]
    tasks: [{phase: picking}]
  ur5_center:
    embodiment: ur5
    camera: {yaw: 0.0, offset: [-0.95, 0.0, 0.0], scale: 1.0, appearance_mix: 0.3, position_noise: 0.004}
    items: [red_wood_block, blue_wood_block, blue_ceramic_cup, clear_glass_cup, blue_glue_gun, yellow_tape,
            silver_duct_tape, green_spray_paint, white_paint_can]
    tasks: [{phase: picking}]
  ur5_right:
    embodiment: ur5
    camera: {yaw: -0.6, offset: [-0.9, -0.5, 0.0], scale: 0.9, appearance_mix: 0.3, position_noise: 0.004}
    items: [natural_wood_block, blue_wood_block, red_plastic_cup, clear_glass_cup, black_glue_gun, yellow_glue_gun,
            white_masking_tape, black_tape, blue_paint_bottle]
    tasks: [{phase: picking}]

# The team-to-team world (the paper's Fig. 3): an 8 m x 6 m floor with a water pool, four monitoring points where the
# user may be (M1-M4), three item areas (I1 and I2 tables, the I3 drawer), two delivery points (D1, D2), and seven
# robots. Nobody is told what it may do: reach follows from the bodies and the layout. The boat cannot leave the
# pool and its camera only reaches M1 and M2; the arms are bolted next to their own table or drawer; Pepper's
# workspace (its tether and the floor it is allowed on) covers I1 and both delivery points but keeps it more than its
# sight range from every monitoring point; Spark has no camera mast and no arm, only a basket.
# `tasks` is each robot's expert repertoire (what its scripted demonstrations show); the tests check it against
# what the geometry allows. Coordinates are metres in the world frame; `base` is x, y, z, yaw of a fixed base.
name: team
kind: team
description: Seven heterogeneous robots monitor a user, fetch an item, hand it over and deliver it.
floor: [0.0, 0.0, 8.0, 6.0]
ceiling: 3.0
hold_frames: 5
noise: {sensor: 1.0, actuator: 1.0, actuator_std: 0.03}
# Robots run a planned action sequence (a chosen candidate) through a trajectory-tracking driver: each step it closes
# half of the error between the sensed state and where the plan would be without noise (`Driver` in world_file.py).
driver: {tracking_gain: 0.5}
teams:
  demonstrator: [tello, dual_arm, spark]
  learner: [cuboat, single_arm, pepper, diablo]
areas:
  M1: {kind: monitoring, position: [2.9, 0.8, 0.8]}
  M2: {kind: monitoring, position: [0.8, 2.9, 0.8]}
  M3: {kind: monitoring, position: [3.0, 5.4, 0.8]}
  M4: {kind: monitoring, position: [3.6, 3.6, 0.8]}
  I1:
    kind: items
    surface: table
    slots: [[6.8, 5.12, 0.8], [7.2, 5.12, 0.8], [7.6, 5.12, 0.8]]
    items: [black_tape, yellow_tape, natural_wood_block, blue_wood_block, red_plastic_cup, black_glue_gun, white_paint_can]
    count: 3
  I2:
    kind: items
    surface: table
    slots: [[7.1, 1.3, 0.8], [7.1, 1.6, 0.8], [7.1, 1.9, 0.8]]
    items: [silver_duct_tape, red_wood_block, white_paper_cup, blue_glue_gun, green_spray_paint, clear_glass_cup]
    count: 3
  I3:
    kind: items
    surface: drawer
    slots: [[4.05, 0.45, 0.55], [4.23, 0.45, 0.55], [4.41, 0.45, 0.55], [4.59, 0.45, 0.55], [4.77, 0.45, 0.55],
            [4.95, 0.45, 0.55]]
    items: [yellow_tape, red_wood_block, white_paper_cup, yellow_glue_gun, red_paint_can, blue_wood_block]
  D1: {kind: delivery, position: [5.6, 3.0], radius: 0.35}
  D2: {kind: delivery, position: [7.2, 3.3], radius: 0.35}
obstacles:
  - {name: the pool, rect: [0.0, 0.0, 2.2, 2.2], z: [0.0, 0.05], water: true}
  - {name: the I3 drawer, rect: [3.9, 0.0, 5.1, 0.55], z: [0.0, 0.6]}
  - {name: the I2 table, rect: [6.7, 0.9, 7.45, 2.1], z: [0.0, 0.78]}
  - {name: the Single-Arm's pedestal, rect: [7.45, 1.75, 7.9, 2.25], z: [0.0, 0.9]}
  - {name: the I1 table, rect: [6.4, 5.0, 8.0, 6.0], z: [0.0, 0.78]}
robots:
  tello:
    embodiment: drone
    params: {max_speed: 3.0, max_climb: 1.5, max_yaw_rate: 3.0}
    sight: {range: 2.0, fov: 0.6, height: 0.0, pitch: 0.2, vfov: 0.6}
    radius: 0.12
    home: {x: [2.6, 5.0], y: [1.6, 4.2], z: [0.8, 1.5], yaw: [-3.14, 3.14]}
    tasks: [{phase: monitoring, places: [M1, M2, M3, M4]}]
  cuboat:
    embodiment: boat
    params: {max_speed: 1.5, max_turn_rate: 4.0}
    sight: {range: 1.4, fov: 0.6, height: 0.3, pitch: -0.2, vfov: 0.6}
    radius: 0.2
    workspace: [0.0, 0.0, 2.2, 2.2]
    home: {x: [0.8, 1.8], y: [0.8, 1.8], heading: [-3.14, 3.14]}
    tasks: [{phase: monitoring, places: [M1, M2]}]
  diablo:
    embodiment: carrier_biped
    params: {max_speed: 3.0, max_turn_rate: 3.5, max_height_rate: 0.6, min_height: 0.4, max_height: 1.0}
    sight: {range: 2.0, fov: 0.6, height: 0.3, pitch: 0.0, vfov: 0.6}
    radius: 0.25
    workspace: [0.0, 0.0, 8.0, 6.0]
    carrier: basket
    home: {x: [3.4, 5.6], y: [1.6, 3.6], theta: [-3.14, 3.14], height: [0.5, 0.9]}
    tasks:
      - {phase: monitoring, places: [M1, M2, M3, M4], share: 1.0}
      - {phase: prepare_handover, share: 1.0}
      - {phase: delivery, places: [D1, D2], share: 1.0}
  spark:
    embodiment: wheeled_transporter
    params: {max_speed: 3.0, max_turn_rate: 3.5}
    radius: 0.25
    workspace: [3.6, 0.0, 8.0, 4.2]
    carrier: basket
    home: {x: [5.4, 6.4], y: [1.4, 2.6], theta: [-3.14, 3.14]}
    tasks:
      - {phase: prepare_handover, share: 1.0}
      - {phase: delivery, places: [D1, D2], share: 1.0}
  pepper:
    embodiment: mobile_manipulator
    params: {max_speed: 2.0, max_turn_rate: 4.0, max_hand_speed: 1.0, reach: 0.6}
    camera: {offset: [0.0, 0.0, 1.2], position_noise: 0.01}
    sight: {range: 1.5, fov: 0.6, height: 1.2, pitch: 0.2, vfov: 0.6}
    radius: 0.3
    workspace: [5.3, 2.8, 8.0, 6.0]
    carrier: hand
    home: {x: [5.8, 7.6], y: [3.5, 4.4], theta: [0.6, 2.5], hand_x: [0.2, 0.3], hand_y: [-0.2, -0.1],
           hand_z: [0.7, 0.8]}
    sees: [I1]
    tasks:
      - {phase: picking, places: [I1], share: 1.0}
      - {phase: delivery, places: [D1, D2], share: 1.0}
  single_arm:
    embodiment: fixed_arm
    params: {max_ee_speed: 1.0, shoulder: [0.0, 0.0, 0.95], reach: 1.0, min_z: 0.3}
    camera: {offset: [0.0, 0.0, 1.3], position_noise: 0.005}
    sight: {range: 1.5, fov: 0.8, height: 1.3, pitch: 0.9, vfov: 0.5}
    base: [7.65, 2.0, 0.0, 3.14159]
    handover_spot: [7.3, 2.65]
    home: {ee_x: [0.25, 0.4], ee_y: [-0.1, 0.3], ee_z: [1.0, 1.15]}
    sees: [I2]
    tasks:
      - {phase: picking, places: [I2], share: 1.0}
      - {phase: complete_handover, share: 1.0}
  dual_arm:
    embodiment: dual_arm
    params: {max_ee_speed: 1.0, left_shoulder: [0.0, 0.2, 0.9], right_shoulder: [0.0, -0.2, 0.9], reach: 1.1,
             min_z: 0.3}
    sight: {range: 1.5, fov: 0.8, height: 1.3, pitch: 0.9, vfov: 0.5}
    camera: {offset: [0.0, 0.0, 1.2], yaw: 0.0, position_noise: 0.005}
    base: [4.5, 0.05, 0.0, 1.5708]
    handover_spot: [4.5, 0.92]
    home: {left_x: [0.15, 0.3], left_y: [0.15, 0.3], left_z: [1.0, 1.1], right_x: [0.15, 0.3],
           right_y: [-0.3, -0.15], right_z: [1.0, 1.1]}
    sees: [I3]
    tasks:
      - {phase: picking, places: [I3], share: 1.0}
      - {phase: complete_handover, share: 1.0}

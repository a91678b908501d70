# Rules for ingested spark recordings (no structured intents): where an episode ends says what it achieved.
# Areas are boxes over the robot's state features (here the team world's floor plan, metres, and the basket's load:
# arriving at a drop-off with an empty basket delivers nothing, so a delivery must start loaded).
areas:
  loaded: {basket_load: [0.5, 1.5]}
  D1: {x: [2.5, 3.5], y: [-0.5, 0.5]}
  D2: {x: [2.5, 3.5], y: [1.5, 2.5]}
  arm_bay: {x: [-0.5, 0.5], y: [-0.5, 0.5]}
rules:
  - name: deliveries to D1
    robot: spark
    when: {start_in: loaded, end_in: D1, min_duration_s: 0.5}
    label: deliver to D1
  - name: deliveries to D2
    robot: spark
    when: {start_in: loaded, end_in: D2, min_duration_s: 0.5}
    label: deliver to D2
  - name: handover approach
    robot: spark
    when: {start_in: D1, end_in: arm_bay}
    intent: {phase: prepare_handover}

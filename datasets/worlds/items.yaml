# The item catalogue shared by the team and picking worlds (the paper's fig. S3 / Fig. 5A): five classes, 18 instances
# that differ in colour, shape or material. The simulated world derives each item's appearance from these attributes;
# the annotation vocabulary names them. Instance ids are the join key between the two.
classes:
  wood_block: {name: wood block}
  cup: {name: cup}
  glue_gun: {name: glue gun}
  tape: {name: tape}
  paint: {name: paint}
items:
  - {instance: natural_wood_block, class: wood_block, colour: natural, material: wood, shape: cube}
  - {instance: red_wood_block, class: wood_block, colour: red, material: wood, shape: cylinder}
  - {instance: blue_wood_block, class: wood_block, colour: blue, material: wood, shape: cuboid}
  - {instance: white_paper_cup, class: cup, colour: white, material: paper, shape: tapered}
  - {instance: red_plastic_cup, class: cup, colour: red, material: plastic, shape: tapered}
  - {instance: blue_ceramic_cup, class: cup, colour: blue, material: ceramic, shape: mug}
  - {instance: clear_glass_cup, class: cup, colour: clear, material: glass, shape: cylinder}
  - {instance: yellow_glue_gun, class: glue_gun, colour: yellow, material: plastic, shape: pistol}
  - {instance: blue_glue_gun, class: glue_gun, colour: blue, material: plastic, shape: pistol}
  - {instance: black_glue_gun, class: glue_gun, colour: black, material: metal, shape: pistol}
  - {instance: yellow_tape, class: tape, colour: yellow, material: plastic, shape: roll}
  - {instance: black_tape, class: tape, colour: black, material: plastic, shape: roll}
  - {instance: silver_duct_tape, class: tape, colour: silver, material: cloth, shape: roll}
  - {instance: white_masking_tape, class: tape, colour: white, material: paper, shape: roll}
  - {instance: red_paint_can, class: paint, colour: red, material: metal, shape: can}
  - {instance: white_paint_can, class: paint, colour: white, material: metal, shape: can}
  - {instance: green_spray_paint, class: paint, colour: green, material: metal, shape: spray can}
  - {instance: blue_paint_bottle, class: paint, colour: blue, material: plastic, shape: bottle}

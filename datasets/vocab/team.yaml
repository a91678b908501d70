# Intent vocabulary of the team world (the paper's Fig. 3): five task phases, the places M1-M4, I1-I3, D1-D2, and
# names for the shared item catalogue. Objects are NOT listed here: instances, classes and their attributes come from
# the catalogue below; this file only adds the words people use for them.
#
# Each phase lists its verbs (the first is canonical; the others are synonyms used for variants and understood by the
# parser) and its label templates, detailed -> concise, per intent shape (item / target / place / bare). A template is
# used when every {slot} it names has a value: verb, colour, material, shape, class (an item's), target_colour,
# target_class, place (the id, "M1"), place_name ("the pool corner"). The concise level names only the class (or
# nothing), so all instances of a class share it. A set lists 3-6 templates; labels keep the first 5 that apply and
# differ (a repeated word, "wood wood block", is said once), so an intent without a place still gets 3 or more.
catalogue: ../worlds/items.yaml

phases:
  monitoring:
    verbs: [monitor, watch, observe, keep an eye on, survey]
    templates:
      # Where the user is IS the task: every level keeps the place (a place-less "monitor the user" made all four
      # monitoring tasks share a label and pulled them together in the intention space).
      place:
        - "{verb} {place_name} at {place}"
        - "{verb} {place_name}"
        - "{verb} {place}"
  picking:
    verbs: [pick up, grab, grasp, fetch, retrieve]
    templates:
      item:
        - "{verb} the {colour} {material} {class} from {place_name}"
        - "{verb} a {colour} {material} {class}"
        - "{verb} a {material} {class}"
        - "{verb} a {colour} {class}"
        - "{verb} a {class}"
        - "{verb} an item"
  prepare_handover:
    verbs: [prepare the handover of, get ready to receive, move closer to receive, approach to take over]
    templates:
      item:
        - "{verb} the {colour} {material} {class} at {place}"
        - "{verb} the {colour} {material} {class}"
        - "{verb} a {colour} {class}"
        - "{verb} a {class}"
      place:
        - "{verb} the item at {place_name}"
        - "{verb} the item at {place}"
        - "{verb} an item"
      bare:
        - "{verb} an item from an arm"
        - "{verb} an item"
        - "{verb} the item"
  complete_handover:
    verbs: [hand over, pass, give, hand]
    templates:
      item:
        - "{verb} the {colour} {material} {class} at {place}"
        - "{verb} the {colour} {material} {class}"
        - "{verb} a {colour} {class}"
        - "{verb} a {class}"
      place:
        - "{verb} the item at {place_name}"
        - "{verb} the item at {place}"
        - "{verb} an item"
      bare:
        - "{verb} the held item to the transporter"
        - "{verb} the held item"
        - "{verb} an item"
  delivery:
    verbs: [deliver, bring, carry, transport]
    templates:
      item:
        - "{verb} the {colour} {material} {class} to {place_name} at {place}"
        - "{verb} a {colour} {class} to {place}"
        - "{verb} a {class} to {place}"
        - "{verb} an item to {place}"
      place:
        - "{verb} the item to {place_name} at {place}"
        - "{verb} an item to {place}"
        - "{verb} to {place}"

places:
  M1: {name: the pool corner, aliases: [monitoring point 1, pool corner, the pool leak]}
  M2: {name: the pool steps, aliases: [monitoring point 2, pool steps]}
  M3: {name: the workbench, aliases: [monitoring point 3, workbench]}
  M4: {name: the doorway, aliases: [monitoring point 4, doorway, the door]}
  I1: {name: the side table, aliases: [item point 1, side table]}
  I2: {name: the main table, aliases: [item point 2, main table, the table]}
  I3: {name: the drawer, aliases: [item point 3, drawer]}
  D1: {name: the first drop-off, aliases: [delivery point 1, drop-off 1, first drop-off, delivery area 1]}
  D2: {name: the second drop-off, aliases: [delivery point 2, drop-off 2, second drop-off, delivery area 2]}

# Synonyms for the catalogue's class names and attribute values (the catalogue's own word is always understood).
classes:
  wood_block: [block, wooden block]
  cup: [beaker, drinking cup]
  glue_gun: [hot glue gun]
  tape: [roll of tape, tape roll, adhesive tape]
  paint: [paint can, paint pot]
attribute_words:
  colour:
    natural: [unpainted, plain]
    clear: [transparent]
    silver: [grey, gray]
  material:
    wood: [wooden]
    ceramic: [porcelain]
    cloth: [fabric]
    metal: [metallic]

# Words that carry no intent; the parser skips them and reports every other word it cannot place.
stopwords: [a, an, the, from, to, at, in, "on", of, for, into, with, and, its, it, one, some, this, that, please, up]
# Nouns that name something without saying which ("an item", "the user"): understood, but they add nothing to an intent.
generic_words: [item, items, object, thing, user, arm, transporter, held, robot, basket]

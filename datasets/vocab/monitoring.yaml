# Intent vocabulary of the monitoring world: four robots watch two targets that are not items (a blue box in the
# open, a red box under a table). Targets have a class and a colour like items, so labels drop to the class in the
# same way; the verbs are the team world's monitoring verbs (phases are merged across vocabulary files).
phases:
  monitoring:
    templates:
      target:
        - "{verb} the {target_colour} {target_class} at {place}"
        - "{verb} the {target_colour} {target_class}"
        - "{verb} a {target_colour} {target_class}"
        - "{verb} a {target_class}"

targets:
  blue_box: {class: box, colour: blue}
  red_box: {class: box, colour: red}

target_classes:
  box: [crate, container]

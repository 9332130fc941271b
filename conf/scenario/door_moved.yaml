# @package _global_
# The paper's reactivity test: at 30 % of each demo's duration the door handle (the object
# frame, and with it every learned leaf's goal) turns 10° about the vertical through the handle
# and moves 5 cm sideways (base y).
scenario_name: door_moved
simulate:
  events:
    - {type: move_object, at_fraction: 0.3, translate: [0.0, 0.05, 0.0], rotate_deg: 10.0}

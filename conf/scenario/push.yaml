# @package _global_
# Dynamics, and a 20 N push on the hand for 0.2 s at 30 % of each demo's duration, in a seeded
# random direction.
scenario_name: push
simulate:
  mode: dynamics
  pushes:
    - {at_fraction: 0.3, force: 20.0, duration: 0.2, direction: random}

# @package _global_
# Dynamics, and three 20 N pushes of 0.2 s on the hand per run, each at a seeded random time
# (10-70 % of the demo's duration) in a seeded random direction.
scenario_name: push_random
simulate:
  mode: dynamics
  pushes:
    - {at_fraction: random, force: 20.0, duration: 0.2, direction: random}
    - {at_fraction: random, force: 20.0, duration: 0.2, direction: random}
    - {at_fraction: random, force: 20.0, duration: 0.2, direction: random}

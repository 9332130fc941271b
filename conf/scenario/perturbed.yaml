# @package _global_
# 20 seeded random starts: demo i mod 6's start + uniform ±0.1 rad on every joint.
scenario_name: perturbed
simulate:
  starts: perturbed
  n_perturbed: 20
  perturbation: 0.1

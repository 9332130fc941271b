evaluate:
  n_resample: 250          # both paths resampled to this many points evenly spaced in arc length
  converge_tolerance: 1.0  # a rollout converges if it ends within this distance of the goal (task unit)
  success_tolerance: 0.01  # m, robot tasks: success = every control point within this of its goal at the stop

# @package _global_
# A seconds-long end-to-end run through every stage (CI, tests): same code paths, less work.
# The simulation keeps the task's rates (1 kHz for the robot tasks: the dynamics mode needs them).
profile_name: smoke
preprocess:
  n_points: 100
metric:
  n_updates: 60
  path:
    updates: 10   # the path fine-tune (metric.loss=path), shortened like the direction fit
build_tree:
  fit:            # the fine-tune through the tree (build_tree.fit.enabled, fine_tune=tree), shortened
    updates: 2
    horizon: 0.5
simulate:
  max_starts: 2
  horizon_factor: 2.0

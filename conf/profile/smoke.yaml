# @package _global_
# A seconds-long end-to-end run through every stage (CI, tests): same code paths, less work
profile_name: smoke
preprocess:
  n_points: 100
metric:
  n_updates: 60
simulate:
  max_starts: 2
  horizon_factor: 2.0
  dt: 0.01
  record_every: 4
  hand_rate: 100.0    # dt = 0.01 s: every step
  check_rate: 50.0

preprocess:
  static_threshold: 0.001   # distance from the first/last sample under which a sample is static (task's raw unit)
  smooth_window: 15         # Savitzky-Golay window, samples (odd; 1 = no smoothing)
  smooth_order: 3           # Savitzky-Golay polynomial order (< window)
  n_points: 200             # resampled points per demonstration, evenly spaced in time
  goal_shift: per_demo      # per_demo: every demo ends at the origin (paper); mean: shift by the mean end point
  min_demos: 2              # refuse fewer demonstrations (the metric needs several)
  endpoint_tolerance: null  # refuse demos whose end points spread more than this (raw unit); null = no check

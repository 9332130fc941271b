fit_metric:
  threads: 1   # torch threads for training

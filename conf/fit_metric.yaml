# The fit_metric section. Every key, its default and its unit are in rmpcli/config/schema.py (the one place;
# `rmp fit-metric --help` lists them): write a key here only to change it for every task.
# The energy certificate (rmpcli/learn/certificate.py): dE/dt <= 0 along rollouts of system (1).
fit_metric:
  threads: ${threads}   # torch threads for training: the global threads

fit_metric:
  threads: ${threads}   # torch threads for training (default: the global threads)
  # energy certificate (rmpcli/learn/certificate.py): dE/dt <= 0 along rollouts of system (1)
  cert_starts: 32   # starts sampled in the demos' bounding box grown by 50 %
  cert_dt: 0.01     # s, integration step of the check's rollouts
  cert_steps: 300   # steps per rollout (3 s of motion)

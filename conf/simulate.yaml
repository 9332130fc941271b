simulate:
  dt: 0.005             # integration step, s (semi-implicit Euler)
  horizon_factor: 5.0   # simulated time = horizon_factor x the demo's duration
  damping: 10.0         # γ_d of the learned leaf, B = γ_d M, 1/s
  speed: auto           # terminal speed along the demos, units/s; auto = mean demonstrated speed
  starts: demos         # demos: each demonstration's start
  max_starts: null      # limit the number of rollouts (smoke runs)
  record_every: 4       # store every k-th step

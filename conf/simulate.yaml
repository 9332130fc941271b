simulate:
  dt: 0.005             # integration step, s (semi-implicit Euler)
  horizon_factor: 5.0   # simulated time = horizon_factor x the demo's duration
  damping: 10.0         # γ_d of the learned leaf, B = γ_d M, 1/s
  speed: auto           # terminal speed along the demos, units/s; auto = mean demonstrated speed
  starts: demos         # demos: each demonstration's start
  max_starts: null      # limit the number of rollouts (smoke runs)
  record_every: 4       # store every k-th step
  # robot=panda only (rmpcli/sim/robot.py): start sets, rates, scene checks, events
  n_perturbed: 20       # starts=perturbed: this many starts, demo i mod K's start + uniform noise
  perturbation: 0.1     # rad per joint, ± uniform (seeded by the top-level seed)
  start_q: []           # starts=explicit: rows of 7 joint angles, rad
  learned_rate: 50.0    # Hz, learned leaves (their root RMP held in between)
  hand_rate: 1000.0     # Hz, hand-designed leaves (joint limits, damping, collision)
  check_rate: 100.0     # Hz, PyBullet contact/clearance queries and the convergence check
  stop_tolerance: 0.002 # m: converged when every learned control point is this close to its goal ...
  stop_speed: 0.01      # rad/s: ... and every joint slower than this
  contact_distance: 0.0 # m: a closest distance at or below this is a contact
  max_clearance: 0.5    # m: clearances are capped here
  gui: false            # PyBullet GUI for the first rollout (needs a display)
  events: []            # [{type: move_object, at_fraction: 0.3, translate: [dx, dy, dz] m, rotate_deg: 10}, {type: add_obstacle, obstacle: NAME, at: 2.0}]
  pybullet: true        # false: no PyBullet scenes (no contacts/clearance; for large batched studies, e.g. 1000 starts)
  # robot=panda, simulate.mode=dynamics (rmpcli/sim/dynamics.py, docs/control.md): PyBullet physics
  # at 1/dt Hz, the policy's q̈ integrated into a desired (q, q̇) tracked by computed torque + joint PD
  mode: kinematic       # kinematic | dynamics
  kp: 900.0             # 1/s², PD stiffness per unit inertia (ω = 30 rad/s)
  kd: 60.0              # 1/s, PD damping per unit inertia (2ω: critically damped)
  delay_ticks: 0        # 0 or 1: the torque reaches the joints one control tick late
  encoder_noise: 0.0    # rad, std of seeded Gaussian noise on the measured joint angles
  pushes: []            # [{at_fraction: 0.3 | random, force: 20 N, duration: 0.2 s, direction: random | [x, y, z]}]
  settle_time: 1.0      # s: a converged rollout runs on this long under control (a pushed drawer comes to rest)
  reference: desired    # desired: the policy runs on the desired state (open loop), the arm tracks it; integrated: policy on the measured state, desired open loop (winds up in contact); anchored: desired one tick ahead of the measured state (stalls on friction)

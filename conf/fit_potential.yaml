fit_potential:
  solver: CLARABEL          # cvxpy solver for the bias QP (CLARABEL is exact here; OSQP struggles)
  goal_constraint: penalty  # penalty: goal_weight·|∇Φ(goal)|² + exact linear tilt; exact: the paper's literal equality
  goal_weight: 1000.0
  # stability certificate: gradient-flow search for stationary points of Φ other than the goal,
  # from the demos' points; if one is found, refit with the next factor of potential.sigma
  sigma_escalation: [1.0, 1.5, 2.0]
  goal_tolerance_sigmas: 2.0   # an end within this many sigma of the goal counts as converged

fit_potential:
  solver: CLARABEL          # cvxpy solver for the bias QP (CLARABEL is exact here; OSQP struggles)
  goal_constraint: penalty  # penalty: goal_weight·|∇Φ(goal)|² + exact linear tilt; exact: the paper's literal equality
  goal_weight: 1000.0

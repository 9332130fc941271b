# Warped-demonstration potential (METHOD.md §3), lengths in the subtask's unit (m for robots)
sigma: 0.02    # Gaussian kernel width of the weights w_t
eta: 100.0     # log-cosh sharpness: the pull toward a centre fades within ~1/eta
ridge: 1.0e-6  # λ on the dimensionless biases φ0/L (L = nominal path length)
min_slope: 0.0  # φ0_t - φ0_{t+1} ≥ min_slope·‖ζ_t - ζ_{t+1}‖ (paper: 0)
max_slope: .inf # φ0_t - φ0_{t+1} ≤ max_slope·‖ζ_t - ζ_{t+1}‖ (paper: no bound)

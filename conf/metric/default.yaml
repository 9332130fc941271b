# Cholesky MLP metric (paper Fig. 2 and App. B.1)
type: cholesky_mlp   # cholesky_mlp | identity (potential-only ablation)
hidden: [128, 64]
eps: 0.001           # diagonal of L is |.| + eps
lr: 0.005
weight_decay: 3.0e-5
n_updates: 1000      # full-batch Adam updates
loss: direction      # direction: eq. 8 (the paper) | path: eq. 8, then fine-tuned through rollouts (rmpcli/learn/path.py)
criterion: l2        # l2 | smooth_l1: penalty on the direction error of eq. 8
path:                # the path fine-tune (metric.loss=path); lengths are fractions of the mean demo length
  updates: 100       # Adam updates
  lr: 0.001
  window: 0.25       # arc length of each multiple-shooting window
  step: 0.015        # Euler step of the windows' rollouts
  starts_per_demo: 12
  direction_weight: 0.01  # the direction loss as a regulariser
max_angle_deg: 180   # train on points whose direction is < this from -∇Φ; 180: all (paper); 90 drops the unfittable
                     # ones: no stalls on LASA, 18 vs 21/26 shapes below both baselines (docs/benchmarks/lasa.md)

# Cholesky MLP metric (paper Fig. 2 and App. B.1)
type: cholesky_mlp   # cholesky_mlp | identity (potential-only ablation)
hidden: [128, 64]
eps: 0.001           # diagonal of L is |.| + eps
lr: 0.005
weight_decay: 3.0e-5
n_updates: 1000      # full-batch Adam updates
loss: l2             # l2 | smooth_l1
max_angle_deg: 180   # train on points whose direction is < this from -∇Φ; 180: all (paper); 90 drops the unfittable
                     # ones: no stalls on LASA, 18 vs 21/26 shapes below both baselines (docs/benchmarks/lasa.md)

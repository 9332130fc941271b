# Cholesky MLP metric (paper Fig. 2 and App. B.1)
type: cholesky_mlp   # cholesky_mlp | identity (potential-only ablation)
hidden: [128, 64]
eps: 0.001           # diagonal of L is |.| + eps
lr: 0.005
weight_decay: 3.0e-5
n_updates: 1000      # full-batch Adam updates
loss: l2             # l2 | smooth_l1

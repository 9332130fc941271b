# Ablation: no learned metric, M = I (the potential alone)
type: identity
hidden: [128, 64]
eps: 0.001
lr: 0.005
weight_decay: 3.0e-5
n_updates: 0
loss: direction
criterion: l2

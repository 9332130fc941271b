# Ablation: no learned metric, M = I (the potential alone)
type: identity
n_updates: 0

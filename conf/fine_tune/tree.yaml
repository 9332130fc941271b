# @package _global_
# The learned leaves fine-tuned together through the tree (build_tree.fit, rmpcli/learn/tree_fit.py), starting
# from the best per-leaf option: the residual warp and the path loss. The warps are trained too.
# Measurements: docs/benchmarks/tree_fit.md.
metric:
  loss: path
  warp:
    type: residual
build_tree:
  fit:
    enabled: true
    warp: true

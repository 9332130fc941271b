# rmp: the one root config every command composes. Values only; schema in rmpcli/config/schema.py.
# Order matters: later entries override earlier ones (task and profile override stage defaults).
defaults:
  - rmp_schema   # every key and its default: rmpcli/config/schema.py (registered by rmpcli/config/compose.py)
  - potential: default
  - metric: default
  - robot: point
  - tree: none
  - fine_tune: none   # fine_tune=tree: the learned leaves fine-tuned together through the tree
  - preprocess
  - select_nominal
  - fit_potential
  - fit_metric
  - build_tree
  - simulate
  - evaluate
  - task: lasa
  - scenario: nominal
  - profile: full
  - _self_

# Folder of this run's stage outputs (<run_dir>/01_preprocess/demos.h5, ...). Relative paths
# resolve against the current directory.
run_dir: outputs/${task.name}
# Every other root key (variant, seed, threads, allow_stale) and its default: rmpcli/config/schema.py (RootCfg).

# rmp: the one root config every command composes. Values only; schema in rmpcli/config/schema.py.
# Order matters: later entries override earlier ones (task and profile override stage defaults).
defaults:
  - potential: default
  - metric: default
  - robot: point
  - tree: none
  - preprocess
  - select_nominal
  - fit_potential
  - fit_metric
  - build_tree
  - simulate
  - evaluate
  - task_base
  - task: lasa
  - scenario: nominal
  - profile: full
  - _self_

# Folder of this run's stage outputs (<run_dir>/01_preprocess/demos.h5, ...). Relative paths
# resolve against the current directory.
run_dir: outputs/${task.name}
# A variant of the task (a scenario, tree, metric, potential or profile chosen on the command line)
# runs in outputs/<task>/<group>-<choice> instead (rmpcli/config/compose.py); variant=NAME names it.
variant: ""
seed: 0
# Threads of torch and BLAS/OpenMP for every stage (rmpcli/threads.py). The problems are small:
# one thread is fastest, and more spin against each other on a shared machine.
threads: 1
# Use inputs made from files that changed since (a stale policy.h5 after rmp fit-metric --force):
# refused unless true (--allow-stale on any command).
allow_stale: false

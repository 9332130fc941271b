# @package _global_
# Drawer closing with a bar across the demonstrated path and a collision RMP on the arm
# (conf/tree/drawer_obstacle.yaml).
defaults:
  - override /tree: drawer_obstacle
scenario_name: drawer_obstacle

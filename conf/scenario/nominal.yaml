# @package _global_
# From each demonstration's start, nothing moves (the default).
scenario_name: nominal

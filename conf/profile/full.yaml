# @package _global_
# The paper's settings (nothing to override)
profile_name: full

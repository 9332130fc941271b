# The build_tree section. Every key, its default and its unit are in rmpcli/config/schema.py (the one place;
# `rmp build-tree --help` lists them): write a key here only to change it for every task.
build_tree: {}

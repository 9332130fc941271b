# The preprocess section. Every key, its default and its unit are in rmpcli/config/schema.py (the one place;
# `rmp preprocess --help` lists them): write a key here only to change it for every task.
preprocess: {}

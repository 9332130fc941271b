# The select_nominal section. Every key, its default and its unit are in rmpcli/config/schema.py (the one place;
# `rmp select-nominal --help` lists them): write a key here only to change it for every task.
select_nominal: {}

# Warped-demonstration potential (docs/method.md §3), lengths in the subtask's unit (m for robots): the defaults
# of rmpcli/config/schema.py (PotentialCfg), the one place; `rmp fit-potential --help` lists them.
{}

# The fit_potential section. Every key, its default and its unit are in rmpcli/config/schema.py (the one place;
# `rmp fit-potential --help` lists them): write a key here only to change it for every task.
# The stability certificate: a gradient-flow search for stationary points of Φ other than the goal, from
# the demos' points; if one is found, the fit is redone with the next factor of potential.sigma_escalation.
fit_potential: {}

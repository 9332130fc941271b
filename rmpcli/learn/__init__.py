"""Fitting the learned leaf: the potential (a QP on the nominal) and the metric (an MLP)."""

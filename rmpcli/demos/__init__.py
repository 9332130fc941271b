"""Demonstrations: loading and validating demo files (:mod:`.loaders`) and preprocessing them."""

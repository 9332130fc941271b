"""Typed configuration: schemas, Hydra composition, validation."""

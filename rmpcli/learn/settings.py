"""Typed settings of the fits' checks: the few config values each reads (built by ``rmpcli.stages.settings``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class LeafRun:
    """A learned leaf rolled out alone in its subtask space, as a point task's simulate does it."""

    dt: float  # s, integration step (simulate.dt)
    damping: float  # 1/s, γ_d (simulate.damping); the gain is damping × speed
    speed: float | None  # subtask unit/s (simulate.speed); None: the demos' mean speed
    record_every: int  # integration steps per recorded sample (simulate.record_every)
    horizon_factor: float  # a rollout runs for this × its demo's duration (simulate.horizon_factor)


@dataclass(frozen=True)
class Certification:
    """The certificate samples of fit-metric (rmpcli.learn.certificate)."""

    seed: int  # sample seed: seed for the eigenvalue box, seed + 1 for the energy starts
    starts: int  # energy-rate rollouts (fit_metric.cert_starts)
    dt: float  # s, their step (fit_metric.cert_dt)
    steps: int  # their length in steps (fit_metric.cert_steps)
    min_flow_gain: float  # the flow-gain check's limit (fit_metric.min_flow_gain)


@dataclass(frozen=True)
class Arrival:
    """When a rollout has arrived, and how paths are compared."""

    tolerance: float  # subtask unit (robot tasks: m): the final distance to the goal under which it arrived
    key: str  # the config key ``tolerance`` comes from, for messages
    n_resample: int  # points per path, evenly spaced in arc length, for DTW (evaluate.n_resample)


@dataclass(frozen=True)
class CertifiedFit:
    """One subtask's certified metric fit (rmpcli.learn.certified)."""

    seed: int  # the first attempt's training seed; refit k uses seed + 1000 k
    refits: int  # refits allowed while a certificate fails (fit_metric.convergence_refits)
    metric: Any  # the ``metric`` config section (rmpcli.learn.training.train_subtask reads it)
    run: LeafRun
    cert: Certification
    arrival: Arrival
    robot: bool  # a robot task: also the tracking check (the leaf alone against its potential alone)


@dataclass(frozen=True)
class TreeRun:
    """The compiled tree rolled out kinematically from the demo starts, at simulate's rates (no scene)."""

    dt: float  # s (simulate.dt)
    learned_every: int  # integration steps between learned-leaf evaluations
    hand_every: int  # integration steps between hand-designed-leaf evaluations
    record_every: int  # integration steps per recorded sample
    horizon_factor: float  # a rollout runs for this × its demo's duration
    stop_tolerance: float  # m: settled when every learned point is this near its goal ...
    stop_speed: float  # rad/s: ... and ‖q̇‖∞ is below this

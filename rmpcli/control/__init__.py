"""The torque controller of a compiled policy, shared by ``simulate.mode=dynamics`` and ``rmp deploy``."""

from rmpcli.control.torque import REFERENCES, Gains, Rates, TorqueController

__all__ = ["REFERENCES", "Gains", "Rates", "TorqueController"]

"""Compatibility: the simulated board lives in :mod:`jam_controller.boards.sim`."""

from .boards.sim import SimulatedBoard, declare_sim_parameters, fault_problem  # noqa: F401

__all__ = ["SimulatedBoard", "declare_sim_parameters", "fault_problem"]

"""Flight simulator: the true motion of master and slave, their IMUs by inverse strapdown, the
sensor errors and the complex dynamic environment, scenarios in config/scenarios/*.yaml."""
from transfer_alignment.sim.scenario import (Flight, error_free, load_scenario, paper_groups,
                                             simulate)

__all__ = ["Flight", "error_free", "load_scenario", "paper_groups", "simulate"]

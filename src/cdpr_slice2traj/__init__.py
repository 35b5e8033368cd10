"""cdpr-plan: G-code to cable trajectories for cable-driven parallel robot printers."""
__version__ = "0.1.0"

"""Simulation: the scenario, the plant, the closed loops (scalar, batch, continuous), preflight."""

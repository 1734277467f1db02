"""Laptop side of cheetah-adapt: steady-state MLP, DMDc model, recursive least squares, DMDc-MPC."""

"""Fault tools: link sweep, friction sweep and the soak."""

"""Clocks, the fixed-rate scheduler and latency estimation/compensation."""

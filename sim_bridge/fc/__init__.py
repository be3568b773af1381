"""Flight-controller emulation (PX4-shaped): pure state machines and loops, no I/O."""

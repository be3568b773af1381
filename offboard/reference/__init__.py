"""Reference trajectories (the paper's helix, hover, point-to-point)."""

from offboard.reference.trajectories import RefSample, Trajectory, make_trajectory

__all__ = ["RefSample", "Trajectory", "make_trajectory"]

"""Rotor health monitoring: harmonics, thresholds, fault isolation (ROS-free core)."""

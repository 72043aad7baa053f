"""Shared Stable-Baselines3 machinery for sb3_initsets (buffers, data structures)."""

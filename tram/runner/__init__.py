"""Sweep planning, job execution and rollouts."""

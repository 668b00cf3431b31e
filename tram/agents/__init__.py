"""Policies: scripted baselines, deep Q-learning agents, belief-based agents."""

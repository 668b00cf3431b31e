"""Thesis tables and figures regenerated from the results database."""

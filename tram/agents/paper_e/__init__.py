"""Paper E's learners: source models, MLEMTRL, Meta-MLEMTRL and PSRL (kinds.py)."""

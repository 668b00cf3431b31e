"""Paper B's reports: Table 1 (B1), Figs. 6-7 (B6, B7) and the episodes to converge (Bconv);
registered by reports.py."""

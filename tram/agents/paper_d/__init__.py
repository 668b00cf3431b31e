"""Paper D's agents: the scripted baselines that read its observation (take way / yield), and
the belief-state agents over the particle filter of `tram.belief` (QPF, QID, QMDP, QMDP-IE)
with the belief env wrapper and QPF's particle network. Registered by `kinds.py`."""

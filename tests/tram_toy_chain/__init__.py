"""A toy non-driving paper, plugged into tram from outside the package (issue 16's proof).

A 5-state Chain MDP (Dearden et al.), a scripted agent that always moves forward, a PSRL
learner whose result is its training curve, and a regret table and figure. It is declared in
`plugin.py` and found through $TRAM_PLUGINS: no file of tram/ names it.
"""

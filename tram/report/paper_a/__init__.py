"""Paper A's reports (DQN and DRQN on the short-term-goal intersection).

`reports`: the results table and Figs. 4-7, registered as A1 (table) and A4-A7 (figures), the
module its plug-in (tram/plugins/paper_a.py) names; `data`: the numbers, from the evaluation
runs (episodes) and the training runs' learning curves (metrics) of the `paperA` experiment's
plan; `figures`: the drawings.
"""

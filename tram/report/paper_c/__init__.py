"""Paper C's reports (Ensemble RPF with a confidence criterion).

`reports`: Table C1 and Figs. 4-8 and the trade-off figure, registered as C1, C4-C8 and
Ctradeoff (the module its plug-in, tram/plugins/paper_c.py, names); `data`: the evaluation
runs of the plan's checkpoints and episodes replayed from them; `figures`: the drawings.
"""

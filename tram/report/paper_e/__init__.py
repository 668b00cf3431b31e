"""Paper E's reports (model-transfer RL: MLEMTRL, Meta-MLEMTRL, PSRL).

`reports`: Figs. 2-4 and Tables 1-2, registered as E2-E4 (figures) and E1, E2 (tables), the
module its plug-in (tram/plugins/paper_e.py) names; `data`: the numbers, from the training runs
of the `paperE` experiment's plan (metrics and summaries) and the pure rules applied to them;
`figures`: the drawings.
"""

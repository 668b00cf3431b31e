"""Paper E's numerical core: MLEMTRL's model estimation, planning and Meta-MLEMTRL's mixing.

- `estimate`: maximum-likelihood weights on the simplex over source models (thesis E.2-E.7),
  tabular (product of multinomials) and linear-Gaussian; realisability by a linear program.
- `planning`: value iteration batched over models (E.8) and LQR gains (Riccati).
- `meta`: Meta-MLEMTRL's posterior choice between the MLEMTRL and the empirical model (Alg. 7).

numpy, scipy and cvxpy only; nothing from the rest of tram.
"""

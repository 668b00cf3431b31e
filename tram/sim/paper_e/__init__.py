"""Paper E's task families (MLEMTRL, thesis Paper E §8): Chain, CartPole and the DeepMind
Control Suite's LQR, each a distribution over tasks whose physical parameters are env params.

One module per family (`chain`, `cartpole`, `lqr`: parameters, a numpy batch simulator, its
vector and single gymnasium envs), the counter-RNG tags (`streams`) and the env kinds
(`kind`, named by the `paperE` plug-in, tram/plugins/paper_e.py).
"""

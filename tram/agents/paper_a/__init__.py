"""Paper A's agents (Learning negotiating behavior between cars in intersections using deep
Q-learning): the DQN on a single observation (`stg_dqn`) and the DRQN (`stg_drqn`) with the
network of eqs. A.9-A.14, on any car-set env kind. Registered by `kinds.py`, which imports
neither torch nor a simulator; the rest loads on first use."""

"""The thesis's own numbers, shown beside ours and always labelled as the paper's.

Paper D, Table 3 (4-car scenario) and Table 4 (overtake scenario), thesis pp. Paper D §5.
Rates are percent, success time seconds, training time hours. A row with "thresholds" is the
paper's value at those evaluation thresholds only (QMDP-IE: zeta_threshold = 0.9, §5.4).
"""

from __future__ import annotations

PAPER_D_TABLE_3 = {
    "Oracle DQN": {
        "goal": 84.50,
        "safe_stop": 14.45,
        "collision": 1.05,
        "deadlock": 0.00,
        "success_time": 15.49,
        "training_time_h": 31,
    },
    "QMDP-IE": {
        "goal": 80.00,
        "safe_stop": 18.15,
        "collision": 1.35,
        "deadlock": 0.50,
        "success_time": 17.14,
        "training_time_h": None,
        "thresholds": {"zeta_threshold": 0.9},
    },
    "QMDP": {
        "goal": 71.95,
        "safe_stop": 15.05,
        "collision": 5.70,
        "deadlock": 7.30,
        "success_time": 20.56,
        "training_time_h": None,
    },
    "QID": {
        "goal": 85.60,
        "safe_stop": 10.40,
        "collision": 3.70,
        "deadlock": 0.30,
        "success_time": 16.64,
        "training_time_h": 119,
    },
    "QPF": {
        "goal": 63.50,
        "safe_stop": 21.80,
        "collision": 12.15,
        "deadlock": 2.55,
        "success_time": 16.61,
        "training_time_h": 124,
    },
}

PAPER_D_TABLE_4 = {
    "Oracle DQN": {
        "goal": 89.80,
        "safe_stop": 0.15,
        "collision": 10.05,
        "deadlock": 0.00,
        "success_time": 16.01,
    },
    "QMDP-IE": {
        "goal": 94.55,
        "safe_stop": 0.20,
        "collision": 4.60,
        "deadlock": 0.65,
        "success_time": 16.62,
        "thresholds": {"zeta_threshold": 0.9},
    },
    "QMDP": {
        "goal": 79.70,
        "safe_stop": 10.20,
        "collision": 5.95,
        "deadlock": 4.15,
        "success_time": 19.84,
    },
    "QID": {
        "goal": 96.89,
        "safe_stop": 0.11,
        "collision": 2.53,
        "deadlock": 0.47,
        "success_time": 16.38,
    },
    "QPF": {
        "goal": 96.15,
        "safe_stop": 0.10,
        "collision": 3.70,
        "deadlock": 0.05,
        "success_time": 17.62,
    },
}

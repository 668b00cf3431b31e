"""A run row and a provenance as the store tests record them, one definition for all."""

#: A run's columns less its key (add "key" where a test needs it)
RUN_ROW = {
    "kind": "eval",
    "experiment": "e",
    "agent": "a",
    "agent_kind": "always_yield",
    "scenario": "s",
    "seed": 0,
    "thresholds": {},
    "config": {"x": 1},
    "depends_on": None,
}
PROV = {"code_version": "abc", "code_dirty": False, "packages": {}, "host": "h"}

"""The plug-in contract: what every layer above knows of a paper, and nothing of any paper.

- `envs`: `EnvKind` (a simulator family: params, vector env factory, observation variants and
  layout, `OutcomeSpec`, evaluation-time `EvalOverride`s), `register_env_kind`, `env_kinds`.
- `agents`: `AgentKind` (resolve, build, train, thresholds, ...), `TrainOutput`,
  `register_agent_kind`, `agent_kinds`.
- `agent`: the batched `Agent` protocol; `rollout`: the evaluation episode loop.
- `plugins`: how a paper declares its modules (`Plugin`) and how tram finds them.

It imports no paper and no layer above it (import-linter holds that: pyproject.toml).
"""

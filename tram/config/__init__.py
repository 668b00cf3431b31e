"""experiments.toml: loading, validation and resolution into canonical configs."""

from tram.config.experiments import (  # noqa: F401
    AgentSpec,
    ExperimentsFile,
    ExperimentSpec,
    ProfileSpec,
    ScenarioSpec,
    load_experiments,
)

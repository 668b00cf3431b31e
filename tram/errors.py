"""User-facing errors: one line that names the problem and the fix."""


class TramError(Exception):
    """An error caused by the user's input; the CLI prints it as one line and exits 2."""

    exit_code = 2

    def __init__(self, problem: str, fix: str | None = None):
        self.problem = problem
        self.fix = fix
        super().__init__(self.line())

    def line(self) -> str:
        return f"{self.problem} ({self.fix})" if self.fix else self.problem


class ConfigError(TramError):
    """experiments.toml is malformed or names something unknown."""


class StoreError(TramError):
    """The results database cannot be used (wrong schema version, unreachable URL)."""


class EmptyDatabase(StoreError):
    """The database holds no tables yet: nothing to read (a sweep creates them)."""

"""The exohil exception tree: every error the package raises derives from ExohilError."""


class ExohilError(Exception):
    """Base of every error raised by exohil."""


class ConfigError(ExohilError):
    """A configuration value is missing, mistyped, unknown or out of range.

    Attributes:
        key: Dotted path of the offending key (e.g. ``controllers.antsmc.delta``); empty when the
            error concerns the file as a whole.
    """

    def __init__(self, key: str, message: str) -> None:
        self.key = key
        self.message = message
        super().__init__(f"{key}: {message}" if key else message)

    def under(self, prefix: str) -> "ConfigError":
        """Return the same error with its key nested under ``prefix``."""
        key = f"{prefix}.{self.key}" if self.key else prefix
        return ConfigError(key, self.message)


class SimulationError(ExohilError):
    """The simulated plant produced a non-finite state (the run diverged)."""

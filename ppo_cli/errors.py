"""The one exception type for bad user input: printed as one line, exit code 2."""


class ConfigError(Exception):
    """A config value, env or checkpoint the run cannot use; the message names it."""

"""The project's one exception type for errors a user can cause."""


class DrakeIbvsError(ValueError):
    """Bad input or degenerate geometry; the message says what is wrong and what to do."""

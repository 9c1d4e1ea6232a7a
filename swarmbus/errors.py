"""The one exception type that the CLI turns into a one-paragraph message and a non-zero exit."""


class SwarmbusError(Exception):
    """A user-facing error: its message names the file, the key and what is allowed."""

"""The one exception type the command line turns into a one-line message."""


class DrakecapError(Exception):
    """A problem with the user's input or environment, stated for the user."""

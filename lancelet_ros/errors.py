"""The project's user-facing errors: a bad file, argument or value, named in the message.

Every error class of the package that reports such a thing derives from `InputError`, so the
`lancelet` command prints them as one line (exit status 2) and lets every other exception,
an internal bug, show its traceback. `InputError` is a `ValueError`: code that caught the
`ValueError` of a validation keeps working.
"""


class InputError(ValueError):
    """A value, file or argument the project refuses; the message names it and why."""


class CommandError(InputError):
    """A bad command-line argument or combination of arguments of the `lancelet` command."""

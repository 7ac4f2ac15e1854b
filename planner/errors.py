"""The base of every error caused by what a user gave (a path, a file, a name, a number).

The CLI turns these into one line on stderr and exit code 2; anything else is a bug
and keeps its traceback.
"""


class UserError(ValueError):
    """Bad input: the message names the thing and says what to do."""

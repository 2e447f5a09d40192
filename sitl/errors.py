"""The error a user's input gets: a file, a flag or a value that cannot be used.

Every layer raises it where it validates what it was given, with a message that names the
problem in one line; ``quad-sitl`` prints that line and exits with status 2. Anything else is
a bug and shows its traceback.
"""


class InputError(ValueError):
    """A mistake in what the user gave; the message is meant for them."""

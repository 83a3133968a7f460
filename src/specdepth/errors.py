"""The one exception type that reaches the user as a one-line message and exit code 2."""


class InputError(Exception):
    """Bad user input: the message names the file, what is wrong and what to do.

    The CLI prints ``str(error)`` on one line and exits with code 2, without a traceback.
    """

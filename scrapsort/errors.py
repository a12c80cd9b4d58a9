"""The one exception type that the command line answers with a single line and exit code 2."""


class UserInputError(Exception):
    """Bad input from the user: a malformed scenario, a missing file, an impossible request.

    The message is one line that names the problem; the command line prints it and exits 2.
    """

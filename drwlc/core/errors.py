"""The one exception type for bad input: its message is the single line a user sees."""


class InputError(Exception):
    """Bad input (file, parameter or data), reported as one line naming it."""

# The one error type the CLI catches: a user mistake or an unusable input, reported as one clear line.


class DdrError(Exception):
    pass

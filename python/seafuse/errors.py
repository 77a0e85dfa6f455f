"""The exceptions seafuse raises, one per way a call can fail.

They follow the exit codes of the ``seafuse`` command line, so a script tells
a bad file from a survey with no answer as a shell script tells exit 3 from 4::

    Error                 base of every seafuse error
    ├── InputError        a file, log or configuration cannot be read or is
    │                     malformed (CLI exit 3); ``path`` names the file
    ├── SettingsError     an option out of range or of the wrong shape
    │                     (also a ValueError)
    └── NoResultError     good input, nothing to give: no transform, no
                          sounding to grid (CLI exit 4)
"""

from typing import Optional

__all__ = ["Error", "InputError", "SettingsError", "NoResultError"]


class Error(Exception):
    """Base of every error seafuse raises."""


class InputError(Error):
    """A file, log or configuration cannot be read or is malformed.

    The message names the file and what is wrong with it; ``path`` is the
    file's path (``None`` when the input was not a file).
    """

    path: Optional[str] = None


class SettingsError(Error, ValueError):
    """An option is out of range or of the wrong shape (the message names it)."""


class NoResultError(Error):
    """Good input with nothing to give: the soundings do not fit the model,
    or too few of them lie over it, or no accepted sounding lands in a grid
    cell (the CLI's exit code 4)."""

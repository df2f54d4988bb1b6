"""The project's two kinds of expected failure, apart from bugs.

``UserError``: a mistake the user can fix (bad spec, bad option, missing or malformed file).  The
CLI prints it on one line and exits 2; operators report it.

``Unusable``: an outcome that is data, not a mistake: a reconstruction that failed, too little steel
in a scan to register it, a calibration tag seen in too few images.  The CLI prints it on one line and exits 3; a dataset records it.

Anything else raised is a bug and keeps its traceback: neither type derives from ``ValueError``, so
no handler written for one of them catches a real ``ValueError`` from numpy or the standard library.
"""


class UserError(Exception):
    """A mistake the user can fix; the message names the field and what is allowed."""

    def __init__(self, message: str, *, field: str = ""):
        self.field = field
        super().__init__(f"{field}: {message}" if field else message)


class Unusable(Exception):
    """The input was valid but gave no usable result; the message says why (a data outcome, exit 3)."""


class ReconstructionFailed(Unusable):
    """Photogrammetry gave no usable cloud; ``details`` holds what was measured on the way."""

    def __init__(self, reason: str, details: dict):
        super().__init__(reason)
        self.reason, self.details = reason, details


class TooLittleSteel(Unusable):
    """A scan holds too few rebar points to register or inspect it."""


class TagNotFound(Unusable):
    """A calibration tag was seen in too few images to triangulate it."""

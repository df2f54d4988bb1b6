"""The one exception type for user mistakes (bad spec, bad option, missing file)."""


class UserError(ValueError):
    """A mistake the user can fix; the message names the field and what is allowed.

    The CLI prints it on one line and exits 2; operators report it.  Anything
    else raised is a bug and keeps its traceback.
    """

    def __init__(self, message: str, *, field: str = ""):
        self.field = field
        super().__init__(f"{field}: {message}" if field else message)

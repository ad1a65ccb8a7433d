"""The kit's own error type.

Every problem with the user's input (a missing floorplan, an empty plan, a pose
inside a wall, a wrong parameter) raises :class:`FpreproError` with a one-line
message that says what is wrong and what to do.  The CLI prints that line and
exits with status 2, without a traceback.
"""


class FpreproError(ValueError):
    """Bad input to the kit; ``str(err)`` is one line meant for the user."""

    def __init__(self, message: str):
        super().__init__(" ".join(str(message).split()))

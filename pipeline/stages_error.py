"""The error a substituted stage raises (its own module so that every stage can import it)."""


class StageError(ValueError):
    """A substituted stage raised, or returned something of the wrong shape, dtype or value.
    ``stage`` is the stage's name (see ``pipeline.stages``)."""

    def __init__(self, stage: str, message: str):
        super().__init__(f"stage '{stage}': {message}")
        self.stage = stage

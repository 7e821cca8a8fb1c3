"""Errors for bad input: each one names the file, the field and the offending value."""


class InputError(ValueError):
    """Input data that cannot be used, with where it is and what is wrong.

    ``source`` is the file (or bag) path, ``field`` the column, topic field or key,
    ``value`` the offending value as found, ``problem`` what is wrong with it.
    """

    def __init__(self, source, field, value, problem):
        self.source = str(source)
        self.field = field
        self.value = value
        self.problem = problem
        super().__init__(f"{self.source}: {field} = {value!r}: {problem}")

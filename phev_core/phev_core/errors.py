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


def load_yaml_mapping(path, what):
    """A YAML file that must hold a mapping; errors name the file (``what``: 'scenario keys'...)."""
    from pathlib import Path

    import yaml

    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as error:
        raise InputError(path, 'file', str(path), f"cannot be read: {error}") from None
    except yaml.YAMLError as error:
        raise InputError(path, 'file', str(path), f"not valid YAML: {error}") from None
    if not isinstance(data, dict):
        raise InputError(path, 'file', data, f"expected a mapping of {what}")
    return data

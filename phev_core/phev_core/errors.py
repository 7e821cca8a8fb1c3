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

    def __reduce__(self):
        # crosses process boundaries (a worker's error reaches the parent as its one line, not
        # as a BrokenProcessPool): rebuilt from its four parts, a value pickle cannot carry as its repr
        plain = (str, bytes, int, float, bool, type(None), list, tuple, dict)
        value = self.value if isinstance(self.value, plain) else repr(self.value)
        return type(self), (self.source, self.field, value, self.problem)


class WriteError(InputError):
    """An output that could not be written (a full disk, permissions): the file, and why."""


def one_line_errors(program):
    """A decorator for a command's main(argv): an InputError ends it with one line
    '<program>: error: ...' on stderr and exit status 2, Ctrl-C or SIGTERM with
    '<program>: interrupted' and the shell's 128 + signal number, never a traceback."""
    import functools
    import sys

    from phev_core.processes import TerminatedAsInterrupt

    def decorate(main):
        @functools.wraps(main)
        def guarded(argv=None):
            stop = TerminatedAsInterrupt()
            try:
                with stop:
                    return main(argv)
            except InputError as error:
                print(f"{program}: error: {error}", file=sys.stderr)
                return 2
            except KeyboardInterrupt:
                print(f"{program}: interrupted", file=sys.stderr)
                return stop.exit_code
        return guarded
    return decorate


MAX_YAML_BYTES = 1 << 20


def load_yaml_mapping(path, what):
    """A YAML file that must hold a mapping; errors name the file (``what``: 'scenario keys'...).

    Hostile files are refused before they cost anything: more than MAX_YAML_BYTES, not
    UTF-8 text, or with aliases (``*name``; an alias bomb expands a few lines into
    gigabytes, and the project's files never need one)."""
    from pathlib import Path

    import yaml

    class StrictLoader(yaml.SafeLoader):
        def compose_node(self, parent, index):
            if self.check_event(yaml.AliasEvent):
                event = self.peek_event()
                raise yaml.YAMLError(f"alias *{event.anchor} at line {event.start_mark.line + 1}: aliases are not "
                                     "accepted in this file")
            return super().compose_node(parent, index)

        def construct_mapping(self, node, deep=False):
            # a key given twice is a mistake, not an override (YAML 1.2 forbids it; PyYAML keeps the last)
            seen = {}
            for key_node, _ in node.value:
                if isinstance(key_node, yaml.ScalarNode):
                    line = key_node.start_mark.line + 1
                    if key_node.value in seen:
                        raise yaml.YAMLError(f"key {key_node.value!r} is given twice (lines {seen[key_node.value]} and "
                                             f"{line}); which one is meant?")
                    seen[key_node.value] = line
            return super().construct_mapping(node, deep)

    path = Path(path)
    try:
        size = path.stat().st_size
        if size > MAX_YAML_BYTES:
            raise InputError(path, 'file', f'{size} bytes', f"larger than {MAX_YAML_BYTES} bytes")
        text = path.read_bytes().decode('utf-8')
        data = yaml.load(text, Loader=StrictLoader)
    except OSError as error:
        raise InputError(path, 'file', str(path), f"cannot be read: {error.strerror or error}") from None
    except UnicodeDecodeError as error:
        raise InputError(path, 'file', str(path), f"not UTF-8 text (byte {error.start})") from None
    except yaml.YAMLError as error:
        raise InputError(path, 'file', str(path), f"not valid YAML: {error}") from None
    except RecursionError:
        raise InputError(path, 'file', str(path), "nested too deeply to be read (lists or mappings inside "
                                                  "each other thousands of levels deep)") from None
    except ValueError as error:        # an integer of thousands of digits (Python's limit on int(str))
        # Python's text ends in advice on sys.set_int_max_str_digits, a fix for code, not for a file
        raise InputError(path, 'file', str(path), f"holds a value that cannot be read: "
                                                  f"{str(error).split(';')[0]}") from None
    if not isinstance(data, dict):
        raise InputError(path, 'file', data, f"expected a mapping of {what}")
    return data

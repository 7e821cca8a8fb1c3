"""Argument types for the project's commands: a number outside its range, NaN or infinite
is refused by the parser in one line naming the option and the value, before anything runs."""

import argparse
import math


def whole_number(least=None, most=None, note=''):
    """An argparse type: a whole number in [least, most] (None: unbounded on that side)."""
    def parse(text):
        try:
            value = int(str(text).strip())
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
        if least is not None and value < least:
            raise argparse.ArgumentTypeError(f"{value}: at least {least}{note}")
        if most is not None and value > most:
            raise argparse.ArgumentTypeError(f"{value}: at most {most}{note}")
        return value
    return parse


def real_number(least=None, most=None, above=None, below=None, unit='', note=''):
    """An argparse type: a finite number >= least, <= most, > above and < below (None: no
    such limit); ``unit`` names what it counts in the message."""
    what = f"a number of {unit}" if unit else 'a number'

    def parse(text):
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {what}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{text}: expected a finite number{note}")
        for limit, holds, words in ((least, lambda v, l: v >= l, 'at least'), (most, lambda v, l: v <= l, 'at most'),
                                    (above, lambda v, l: v > l, 'above'), (below, lambda v, l: v < l, 'below')):
            if limit is not None and not holds(value, limit):
                raise argparse.ArgumentTypeError(f"{value:g}: expected {words} {limit:g}{note}")
        return value
    return parse


positive_int = whole_number(1)
non_negative_float = real_number(least=0.0)
positive_float = real_number(above=0.0)
# a state of charge: a fraction strictly inside (0, 1)
soc_fraction = real_number(above=0.0, below=1.0, note=' (a state of charge, a fraction of the capacity)')

"""The commands' argument types: ranges, NaN and infinity refused, numbers kept exact."""

import argparse

import pytest

from phev_core.arguments import real_number, soc_fraction, whole_number


def test_whole_numbers_in_range_pass_and_others_name_the_limit():
    parse = whole_number(1, 10)
    assert parse('1') == 1 and parse(' 10 ') == 10
    for text, message in (('0', '0: at least 1'), ('11', '11: at most 10'), ('2.0', "'2.0' is not a whole number"),
                          ('nan', "'nan' is not a whole number")):
        with pytest.raises(argparse.ArgumentTypeError, match=message):
            parse(text)


def test_real_numbers_refuse_nan_infinity_and_values_past_open_or_closed_limits():
    parse = real_number(least=0.0, below=5.0, unit='seconds')
    assert parse('0') == 0.0 and parse('4.5') == 4.5
    for text, message in (('nan', 'expected a finite number'), ('inf', 'expected a finite number'),
                          ('-1e-9', 'expected at least 0'), ('5', 'expected below 5'),
                          ('five', "'five' is not a number of seconds")):
        with pytest.raises(argparse.ArgumentTypeError, match=message):
            parse(text)
    assert soc_fraction('0.3') == 0.3
    for text in ('0', '1', '-0.1'):
        with pytest.raises(argparse.ArgumentTypeError, match='a state of charge'):
            soc_fraction(text)

"""The one rule every CSV file writes its values by."""

import math

from line_follow_contract.csv_cells import csv_cell


def test_nan_is_written_as_nan_and_reads_back_as_nan():
    assert csv_cell(math.nan) == 'nan'
    assert math.isnan(float(csv_cell(math.nan)))


def test_numbers_have_six_significant_digits_integers_and_booleans_none():
    assert [csv_cell(value) for value in (0.1234567, 9.38123e-05, 12.5, math.inf)] == [
        '0.123457', '9.38123e-05', '12.5', 'inf']
    assert [csv_cell(value) for value in (3, True, False, 'seed:1')] == ['3', '1', '0', 'seed:1']

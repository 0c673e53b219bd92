"""The typed mail rules and parameter checking every app shares (auvplume.moos.mail, .interface)."""
from __future__ import annotations

import math

import pytest

from auvplume.moos.client import make_message
from auvplume.moos.interface import Param, read_param
from auvplume.moos.mail import MailError, flag, nav_into, number, on_number, text
from auvplume.moos.mission import ConfigError, MissionFile


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, "nan", "inf", "12 m", b"\x01\x02"])
def test_number_refuses_what_is_not_a_finite_number_naming_the_variable(value):
    with pytest.raises(MailError, match="^GAIN"):
        number(make_message("GAIN", value))


def test_number_bounds_and_whole_numbers():
    assert number(make_message("N", " 7 "), lo=1, hi=10, integer=True) == 7
    with pytest.raises(MailError, match="N = 11 is out of range 1..10"):
        number(make_message("N", 11.0), lo=1, hi=10)
    with pytest.raises(MailError, match="must be a whole number"):
        number(make_message("N", 2.5), integer=True)


@pytest.mark.parametrize("value, expected", [("true", True), ("FALSE", False), (" True ", True), (1.0, True), (0.0, False)])
def test_flags_are_true_false_or_one_zero(value, expected):
    assert flag(make_message("ACTIVE", value)) is expected


@pytest.mark.parametrize("value", ["yes", "1", 2.0, 0.5])
def test_anything_else_is_not_a_flag(value):
    with pytest.raises(MailError, match="^ACTIVE"):
        flag(make_message("ACTIVE", value))


def test_text_refuses_a_double():
    assert text(make_message("LIST", "1,2,3")) == "1,2,3"
    with pytest.raises(MailError, match="LIST: expected a string"):
        text(make_message("LIST", 4.0))


def test_entries_hand_only_good_values_to_their_handler():
    seen = []
    entry = on_number(lambda value, time: seen.append((value, time)), lo=0, stamped=True)
    entry.deliver(make_message("X", 3.0, time=12.5))
    with pytest.raises(MailError):
        entry.deliver(make_message("X", -1.0, time=13.0))
    assert seen == [(3.0, 12.5)]
    nav: dict[str, float] = {}
    table = nav_into(nav, ("x", "depth"))
    assert sorted(table) == ["NAV_DEPTH", "NAV_X"]
    table["NAV_DEPTH"].deliver(make_message("NAV_DEPTH", 20.0))
    assert nav == {"depth": 20.0}


def block(text_: str):
    return MissionFile.from_text(f"ProcessConfig = pX\n{{\n{text_}\n}}\n", path="x.moos").process_config("pX")


def test_parameters_are_typed_bounded_and_chosen():
    assert read_param(block("width = 2.5"), Param("width", "double", 1.0, "w", lo=0)) == 2.5
    assert read_param(block("mask = 0x1F"), Param("mask", "int", 0, "m", lo=0)) == 31
    assert read_param(block("method = DBSCAN"), Param("method", "string", "block", "c", choices=("block", "dbscan"))) == "dbscan"
    assert read_param(block("width ="), Param("width", "double", 1.0, "w")) == 1.0   # empty: the default
    with pytest.raises(ConfigError, match=r"'width' = '-1' is outside \[0, inf\] \(x.moos:3\)"):
        read_param(block("width = -1"), Param("width", "double", 1.0, "w", lo=0))
    with pytest.raises(ConfigError, match="'width' = 'nan' is not a number"):
        read_param(block("width = nan"), Param("width", "double", 1.0, "w"))
    with pytest.raises(ConfigError, match="is not one of block, dbscan"):
        read_param(block("method = kmeans"), Param("method", "string", "block", "c", choices=("block", "dbscan")))

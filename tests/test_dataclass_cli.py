"""Config dataclass -> command-line flags: help from field docstrings, typed parsing."""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import pytest

from stagegym.dataclass_cli import add_dataclass_arguments, field_docs, parse_dataclass_args


@dataclass
class _Config:
    steps: int = 100
    """Environment
    interactions."""
    lr: float = 3e-4
    flag: bool | None = None
    """On, off or ``None``."""
    name: str = "x"


def _parse(*argv: str) -> dict:
    parser = argparse.ArgumentParser()
    add_dataclass_arguments(parser, _Config, skip=("name",))
    return parse_dataclass_args(parser.parse_args(list(argv)), _Config)


def test_field_docs_read_the_literal_under_each_field() -> None:
    assert field_docs(_Config) == {
        "steps": "Environment interactions.",
        "flag": "On, off or ``None``.",
    }


def test_flags_parse_to_typed_values_and_absent_ones_are_left_out() -> None:
    assert _parse() == {}
    assert _parse("--steps", "2e3", "--lr", "0.1", "--flag", "off") == {
        "steps": 2000,
        "lr": 0.1,
        "flag": False,
    }
    assert _parse("--flag", "none") == {"flag": None}


def test_bad_values_name_the_flag() -> None:
    with pytest.raises(argparse.ArgumentTypeError, match="--steps"):
        _parse("--steps", "many")
    with pytest.raises(argparse.ArgumentTypeError, match="expected int"):
        _parse("--steps", "1.5")
    with pytest.raises(argparse.ArgumentTypeError, match="boolean"):
        _parse("--flag", "maybe")
    with pytest.raises(SystemExit):  # skipped fields are not flags
        _parse("--name", "y")

"""Argument types and the one-line error parser shared by the command-line tools.

Every bad argument is reported as one line naming the option, the value and the
allowed range (with its unit), and ends the program with exit code 2.
"""
from __future__ import annotations

import argparse
import math
import sys

from .fmu_contract import check_range


class OneLineParser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line on stderr with exit code 2 (no usage dump)."""

    def error(self, message):  # noqa: D401 - argparse API
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def _check(name, text, value, lo, hi, unit, lo_open, hi_open):
    try:
        check_range(name, value, lo, hi, unit, lo_open, hi_open, shown=text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def number(name: str, lo: float = -math.inf, hi: float = math.inf, unit: str = "", integer: bool = False,
           lo_open: bool = True, hi_open: bool = False):
    """argparse type: a finite number (or integer) in the range lo..hi."""
    def convert(text):
        try:
            value = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{name}={text!r} is not {'an integer' if integer else 'a number'}") from None
        _check(name, text, value, lo, hi, unit, lo_open, hi_open)
        return value
    return convert


def number_list(name: str, lo: float = -math.inf, hi: float = math.inf, unit: str = "", lo_open: bool = True):
    """argparse type: a comma-separated list of finite numbers in the range lo..hi."""
    def convert(text):
        try:
            values = [float(v) for v in text.split(",") if v.strip()]
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name}={text!r} is not a comma-separated list of numbers") from None
        if not values:
            raise argparse.ArgumentTypeError(f"{name}={text!r} is empty")
        for v in values:
            _check(name, f"{v:g}", v, lo, hi, unit, lo_open, False)
        return values
    return convert

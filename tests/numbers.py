"""Comparing stored results across machines: structure and every integer and string
exactly, floating-point numbers to a relative 1e-6.

A plan's costs and margins are sums of products of trigonometric functions and square
roots; another CPU's libm and vector units give them in their last bits differently
(AMD EPYC against the Intel Xeon the stored plans were made on: 6e-8 in a cost of 0.57).
A real change of a plan moves a pose by millimetres and its cost by far more.
"""

from __future__ import annotations

import math

REL = 1e-6
ABS = 1e-9


def assert_same_numbers(got: object, want: object, where: str = "") -> None:
    """``got`` equals ``want`` (nested dicts, lists, numbers, strings), floats within
    REL (or ABS near zero); the assertion names the first place that differs."""
    if isinstance(want, dict):
        assert isinstance(got, dict) and got.keys() == want.keys(), (
            f"{where}: keys {sorted(got) if isinstance(got, dict) else got!r} != {sorted(want)}")
        for key in want:
            assert_same_numbers(got[key], want[key], f"{where}.{key}")
    elif isinstance(want, list | tuple):
        assert isinstance(got, list | tuple) and len(got) == len(want), (
            f"{where}: {got!r} != {want!r}")
        for i, (g, w) in enumerate(zip(got, want, strict=True)):
            assert_same_numbers(g, w, f"{where}[{i}]")
    elif isinstance(want, float) and not isinstance(got, bool) and isinstance(got, int | float):
        assert math.isclose(got, want, rel_tol=REL, abs_tol=ABS), f"{where}: {got!r} != {want!r}"
    else:
        assert type(got) is type(want) and got == want, f"{where}: {got!r} != {want!r}"

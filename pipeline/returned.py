"""What a user's function returned (a substituted stage, a shader), checked before it is converted.

``np.asarray`` of an arbitrary value may cost far more than the value: a list of 100,000 short
strings, one of them 4,000 characters long, becomes a 1.6 GB array of fixed-width strings. So a
result is accepted only as numbers, and its size is known before anything is allocated: an
array of a real (or bool) dtype, a number, or a (nested) list or tuple of at most ``limit``
numbers (an array that already exists costs nothing more: its shape is the caller's check).
Anything else raises ``StageError`` naming the stage.
"""
from __future__ import annotations

import numbers

import numpy as np

from .stages_error import StageError

_NUMBER_KINDS = "biuf"   # bool, int, uint, float: what the engine computes with


def as_numbers(value, stage: str, limit: int, who: str = "", noun: str = "numbers"
               ) -> np.ndarray:
    """``value`` as an array of real numbers (bool, int or float), or StageError. ``limit``:
    the most elements the result may have (checked before a list is converted); ``who`` names
    the function in the message ("<who> returned ..."), ``noun`` what it should have returned."""
    who = f"{who} " if who else ""
    if isinstance(value, np.ndarray):
        arr = value
    elif isinstance(value, (numbers.Real, np.bool_)):
        arr = np.asarray(value)
    elif isinstance(value, (list, tuple)):
        _count_numbers(value, stage, who, noun, limit)
        try:
            arr = np.asarray(value)
        except (ValueError, TypeError) as exc:
            raise StageError(stage, f"{who}returned a {type(value).__name__} that is not a "
                                    f"rectangular array of {noun} ({exc})") from None
    else:
        raise StageError(stage, f"{who}returned {type(value).__name__}, not {noun} (an "
                                f"array, a list of numbers or a number)")
    if arr.dtype.kind not in _NUMBER_KINDS:
        raise StageError(stage, f"{who}returned an array of dtype {arr.dtype}, not {noun}")
    return arr


def _count_numbers(value, stage, who, noun, limit) -> None:
    """Walk a nested list/tuple (iteratively, at most ``limit`` leaves): every leaf a number
    or an array of numbers."""
    stack, leaves = [value], 0
    while stack:
        node = stack.pop()
        for item in node:
            if isinstance(item, (list, tuple)):
                stack.append(item)
                continue
            if isinstance(item, np.ndarray) and item.dtype.kind in _NUMBER_KINDS:
                leaves += item.size
            elif isinstance(item, (numbers.Real, np.bool_)):
                leaves += 1
            else:
                raise StageError(stage, f"{who}returned a {type(value).__name__} holding "
                                        f"{type(item).__name__}, not {noun}")
            if leaves > limit:
                raise StageError(stage, f"{who}returned more than {limit} values, more than "
                                        f"its arguments allow")


def result_limit(args, at_least: int = 16) -> int:
    """The most elements a stage's result may have: four times the broadcast size of its array
    arguments (a stage returns one value, or one row, per element it was given)."""
    shapes = [np.shape(a) for a in args if isinstance(a, np.ndarray)]
    try:
        size = int(np.prod(np.broadcast_shapes(*shapes))) if shapes else 1
    except ValueError:
        size = max(int(np.prod(s)) for s in shapes)
    return max(at_least, 4 * size)

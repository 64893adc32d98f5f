"""Per-car info dicts batched as one vector info dict, as Gymnasium's ``VectorEnv._add_info``
batches them: the keys, ``_key`` masks, dtypes and nesting, car by car.

The native vector env's workers turn their cars' infos into columns (:func:`info_columns`,
:func:`pack_columns`), the caller joins the groups' columns (:func:`concat_columns`) and
types them once over all cars (:func:`stack_columns`).
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["Column", "concat_columns", "info_columns", "pack_columns", "stack_columns"]


class _Missing:
    """Marks a car whose info lacks a key (an instance survives pickling as an instance)."""


_MISSING = _Missing()


def _empty(first: Any, n: int) -> NDArray[Any]:
    """The (n, ...) array Gymnasium's ``VectorEnv._add_info`` batches values like ``first``
    into: its own dtype for Python and NumPy scalars and for arrays, objects otherwise."""
    if type(first) in (int, float, bool) or isinstance(first, np.number):
        return np.zeros(n, dtype=type(first))
    if isinstance(first, np.ndarray):
        return np.zeros((n, *first.shape), dtype=first.dtype)
    return np.full(n, None, dtype=object)


def _typed(col: list[Any]) -> NDArray[Any] | None:
    """A column whose values share one scalar type (or one array shape and dtype) as the
    array Gymnasium would batch it into, else ``None``."""
    first = col[0]
    kind = type(first)
    for v in col:
        if type(v) is not kind:
            return None
    if kind is np.ndarray:
        shape, dtype = first.shape, first.dtype
        for v in col:
            if v.shape != shape or v.dtype != dtype:
                return None
        # one copy into an (n, *shape) array, as np.stack makes, without its per-item views
        return np.concatenate(col).reshape(len(col), *shape) if shape else np.stack(col)
    if kind in (int, float, bool) or isinstance(first, np.number):
        return np.array(col, dtype=kind)
    return None


def info_columns(per_env: list[dict[str, Any]]) -> dict[str, list[Any]]:
    """Per-car info dicts as one list of values per key (first-seen key order), what a worker
    sends: ``_MISSING`` where a car lacks the key. Plain lists pickle several times faster
    than small arrays, and the dtypes are chosen once, over all workers' cars, by
    :func:`stack_columns`."""
    first = per_env[0].keys()
    if all(info.keys() == first for info in per_env):
        return {k: [info[k] for info in per_env] for k in first}
    keys = dict.fromkeys(k for info in per_env for k in info)
    return {k: [info.get(k, _MISSING) for info in per_env] for k in keys}


Column = list[Any] | NDArray[Any]  #: one info key's values, car by car


def pack_columns(columns: dict[str, list[Any]]) -> dict[str, Column]:
    """``columns`` with every list of equal-shape, equal-dtype arrays (``reference_action``)
    stacked into one ``(n, ...)`` array: one array pickles several times faster than n small
    ones, and groups of packed columns concatenate in one call."""
    out: dict[str, Column] = {}
    for key, col in columns.items():
        packed = _typed(col) if key != "final_obs" and type(col[0]) is np.ndarray else None
        out[key] = col if packed is None else packed
    return out


def concat_columns(parts: list[dict[str, Column]], sizes: list[int]) -> dict[str, Column]:
    """The columns of consecutive groups of cars (``sizes`` cars each) as one: packed arrays
    that every group has are concatenated, anything else joined as a list."""
    if len(parts) == 1:
        return parts[0]
    first = parts[0].keys()
    if all(part.keys() == first for part in parts):  # the usual case: every key everywhere
        out: dict[str, Column] = {}
        for k in first:
            cols = [part[k] for part in parts]
            packed = _concat_packed(cols)
            out[k] = list(itertools.chain.from_iterable(cols)) if packed is None else packed
        return out
    out = {}
    for k in dict.fromkeys(k for part in parts for k in part):
        cols = [part.get(k) for part in parts]
        packed = _concat_packed(cols)
        out[k] = packed if packed is not None else list(itertools.chain.from_iterable(
            [_MISSING] * m if c is None else c for c, m in zip(cols, sizes, strict=True)))
    return out


def _concat_packed(cols: list[Column | None]) -> NDArray[Any] | None:
    """One array of the groups' packed arrays of a key if every group packed it alike."""
    first = cols[0]
    if type(first) is not np.ndarray:
        return None
    for c in cols:
        if type(c) is not np.ndarray or c.shape[1:] != first.shape[1:] or c.dtype != first.dtype:
            return None
    return np.concatenate(cols)  # type: ignore[arg-type]


def stack_columns(columns: dict[str, Column]) -> dict[str, Any]:
    """Info columns (lists, or arrays from :func:`pack_columns`) as one vector info dict: the
    keys, ``_key`` masks, dtypes and nesting of Gymnasium's ``VectorEnv._add_info`` applied car
    by car."""
    out: dict[str, Any] = {}
    all_present: NDArray[np.bool_] | None = None
    for key, col in columns.items():
        n = len(col)
        if isinstance(col, np.ndarray):
            typed: NDArray[Any] | None = col
        else:
            typed = None if key == "final_obs" else _typed(col)
        if typed is not None:
            if all_present is None:
                all_present = np.ones(n, dtype=np.bool_)
            out[key], out[f"_{key}"] = typed, all_present.copy()
            continue
        present = [i for i, v in enumerate(col) if not isinstance(v, _Missing)]
        first = col[present[0]]
        if key != "final_obs" and isinstance(first, dict):
            array: Any = stack_columns(info_columns(
                [{} if isinstance(v, _Missing) else v for v in col]))
        else:
            array = np.full(n, None, dtype=object) if key == "final_obs" else _empty(first, n)
            for i in present:
                array[i] = col[i]
        mask = np.zeros(n, dtype=np.bool_)
        mask[present] = True
        out[key], out[f"_{key}"] = array, mask
    return out

"""Fixed-shape numeric inputs copied into one buffer and checked for NaN and inf in one operation."""

from __future__ import annotations

import math

import numpy as np


class InputBuffer:
    """Copies fixed-shape named inputs into one preallocated array and rejects NaN/inf cheaply."""

    def __init__(self, shapes: dict[str, tuple[int, ...]]):
        self._names, self._shapes = tuple(shapes), tuple(shapes.values())
        bounds = np.cumsum([0] + [math.prod(shape) for shape in self._shapes]).tolist()
        self._buffer = np.empty(bounds[-1])
        self._starts = dict(zip(self._names, bounds))
        spans = zip(bounds, bounds[1:], self._shapes)
        self.views = tuple(self._buffer[start:stop].reshape(shape) for start, stop, shape in spans)

    def load(self, arrays: tuple[np.ndarray, ...]) -> tuple[np.ndarray, ...]:
        """Copy ``arrays`` in and return float64 views of them; ValueError names a bad input."""
        for name, array, shape, view in zip(self._names, arrays, self._shapes, self.views):
            if getattr(array, "shape", None) != shape and np.shape(array) != shape:
                raise ValueError(f"{name} must have shape {shape}, got {np.shape(array)}")
            view[...] = array
        if not math.isfinite(self._buffer.dot(self._buffer)):  # any NaN or inf makes this non-finite
            for name, view in zip(self._names, self.views):
                if not np.isfinite(view).all():
                    raise ValueError(f"{name} contains NaN or inf: {view.tolist()}")
        return self.views

    def vectors(self, first: str, count: int) -> np.ndarray:
        """(count, 3) view of the 3-vectors stored from input ``first`` on (it may span inputs)."""
        return self._buffer[self._starts[first] : self._starts[first] + 3 * count].reshape(count, 3)

"""A geometry and line families that exist only in the tests, to show that nothing downstream
of :mod:`bullseye.fields.geometry` assumes the plane-parallel rows and columns: the slices, the
slice file and the path statistics must take whatever a geometry says."""

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from bullseye.fields.geometry import Geometry, LineFamily, SampledLines, SlicePlanes
from bullseye.fields.rsd import redshift_space


@dataclass(frozen=True)
class Diagonals(LineFamily):
    """Closed diagonal loops round a periodic slice: line l starts at cell (0, l * stride) and
    steps (+1, ``step``) until it is back, lcm(n0, n1) cells later."""

    step: int = 1
    stride: int = 4

    def sample(self, image, mask=None):
        image = np.asarray(image, dtype=np.float64)
        n0, n1 = image.shape
        t = np.arange(math.lcm(n0, n1))
        rows = t % n0
        cols = (np.arange(0, n1, self.stride)[:, None] + self.step * t) % n1
        valid = None if mask is None else np.asarray(mask)[rows, cols]
        return SampledLines(np.ascontiguousarray(image[rows, cols]), True, valid)


def walk_diagonals(image, step, stride):
    """The lines of :class:`Diagonals`, one cell at a time (its brute-force twin)."""
    n0, n1 = np.shape(image)
    lines = []
    for start in range(0, n1, stride):
        row, col, line = 0, start, []
        while True:
            line.append(float(image[row][col]))
            row, col = (row + 1) % n0, (col + step) % n1
            if (row, col) == (0, start):
                break
        lines.append(line)
    return lines


@dataclass(frozen=True)
class DiagonalGeometry(Geometry):
    """Distortion along x, slices of constant y (array axes (x, z), x along axis 0), paths
    along diagonals ("line of sight") and anti-diagonals ("transverse")."""

    kind: ClassVar[str] = "test-diagonal"

    @property
    def line_of_sight(self):
        return "x"

    def redshift_positions(self, snapshot):
        return redshift_space(
            snapshot.position,
            snapshot.velocity,
            "x",
            snapshot.scale_factor,
            snapshot.cosmology(),
            snapshot.box_size,
        )

    def slice_planes(self, space):
        return SlicePlanes("y", 0)

    def line_families(self, space, stride=4, offset=None):
        return {"line_of_sight": Diagonals(1, stride), "transverse": Diagonals(-1, stride)}

    def attributes(self):
        return {"geometry": self.kind}

    @classmethod
    def from_attributes(cls, attrs):
        return cls()


def twin_line_path_lengths(lines, threshold, kind):
    """Obviously-correct path lengths along closed lines (sequences of values): walk each line
    from every starting crossing to the next crossing of the other type, one segment at a
    time; a line with no crossing is one path of twice its length when it lies on the path's
    side."""
    want_up = kind == "structure"
    lengths = []
    for line in lines:
        values = [float(v) for v in line]
        n = len(values)
        crossings = {}  # segment index -> (position, is_up)
        for i in range(n):
            a, b = values[i], values[(i + 1) % n]
            if (a > threshold) != (b > threshold):
                crossings[i] = (i + (threshold - a) / (b - a), b > threshold)
        if not crossings:
            if (values[0] > threshold) == want_up:
                lengths.append(2.0 * n)
            continue
        for i, (start, is_up) in crossings.items():
            if is_up != want_up:
                continue
            for step in range(1, n + 1):
                seg = i + step
                if seg % n in crossings:
                    end = crossings[seg % n][0]
                    lengths.append((end - start) + n if seg >= n else end - start)
                    break
    return np.array(lengths)

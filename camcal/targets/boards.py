"""Calibration targets: board geometry (object points and point ids), parsed from spec strings.

Spec grammar (fields separated by ``:``, sizes in metres or any unit you like; the calibration
comes out in the same unit)::

    chessboard:COLSxROWS:SQUARE                     inner corners across x, down y; square size
    charuco:SQUARESXxSQUARESY:SQUARE:MARKER:DICT[:legacy]
    circles:COLSxROWS:SPACING[:symmetric|asymmetric]
    aprilgrid:COLSxROWS:TAGSIZE:SPACING_RATIO       Kalibr's AprilGrid, tag36h11

Frames
------
chessboard, charuco, circles follow OpenCV: origin at the first point, x along a row, y down the
board, z into the board, so a camera looking squarely at the printed face has
``cam_from_board.R = I``.

aprilgrid follows Kalibr (``aslam_cv`` ``GridCalibrationTargetAprilgrid``): origin at the
bottom-left corner of tag 0, x to the right, y *up* the printed board, z out of it towards the
viewer. Tag ``k`` sits in tag row ``k // COLS`` (counted from the bottom) and tag column
``k % COLS``. The points form a ``2 ROWS x 2 COLS`` grid of tag corners numbered row-major from
the bottom-left: point ``r * 2 COLS + c`` is at ``x = (c // 2)(1 + SPACING_RATIO) TAGSIZE +
(c % 2) TAGSIZE`` and likewise for ``y`` with ``r``. Tag ``k`` owns points ``(2 i, 2 j)``,
``(2 i, 2 j + 1)``, ``(2 i + 1, 2 j + 1)``, ``(2 i + 1, 2 j)`` (bottom-left, bottom-right,
top-right, top-left; ``i, j`` its tag row and column). ``TAGSIZE`` is the edge of the black square;
tags have a two-bit black border (Kalibr's default ``borderBits = 2``) and Kalibr's small black
squares of side ``SPACING_RATIO TAGSIZE`` touching each tag corner. A camera looking squarely at
the printed face has ``cam_from_board.R = diag(1, -1, -1)``: see :attr:`Target.front_view`.
"""

from __future__ import annotations

import re
from dataclasses import field

import numpy as np

from camcal._dataclass import dataclass
from camcal.errors import InputError

__all__ = [
    "Target",
    "Chessboard",
    "Charuco",
    "CircleGrid",
    "AprilGrid",
    "parse",
    "GRAMMAR",
    "ARUCO_DICTIONARIES",
]

GRAMMAR = (
    "target spec grammar:\n"
    "  chessboard:COLSxROWS:SQUARE                  e.g. chessboard:9x6:0.025 (inner corners)\n"
    "  charuco:SXxSY:SQUARE:MARKER:DICT[:legacy]    e.g. charuco:11x8:0.015:0.011:DICT_5X5_100\n"
    "  circles:COLSxROWS:SPACING[:asymmetric]       e.g. circles:4x11:0.02:asymmetric\n"
    "  aprilgrid:COLSxROWS:TAGSIZE:SPACING_RATIO    e.g. aprilgrid:6x6:0.088:0.3"
)

# OpenCV's predefined dictionaries: name -> (bits per side, number of markers).
ARUCO_DICTIONARIES: dict[str, tuple[int, int]] = {
    **{f"DICT_{b}X{b}_{n}": (b, n) for b in (4, 5, 6, 7) for n in (50, 100, 250, 1000)},
    "DICT_ARUCO_ORIGINAL": (5, 1024),
    "DICT_APRILTAG_16h5": (4, 30),
    "DICT_APRILTAG_25h9": (5, 35),
    "DICT_APRILTAG_36h10": (6, 2320),
    "DICT_APRILTAG_36h11": (6, 587),
    "DICT_ARUCO_MIP_36h12": (6, 250),
}


@dataclass(frozen=True, eq=False)
class Target:
    """A planar calibration target: its points in the board frame and their ids.

    Attributes
    ----------
    kind : str
        ``"chessboard"``, ``"charuco"``, ``"circles"`` or ``"aprilgrid"``.
    spec : str
        Canonical spec string; ``parse(target.spec)`` rebuilds the target.
    object_points : (n, 3) array
        Points in the board frame (``z = 0``), in the spec's unit.
    ids : (n,) int array
        Point ids: ``object_points[k]`` is the point with id ``ids[k]`` (``ids = arange(n)``).
    """

    kind: str = field(init=False, default="")
    object_points: np.ndarray = field(init=False, repr=False)
    ids: np.ndarray = field(init=False, repr=False)

    def _set_points(self, pts: np.ndarray) -> None:
        pts = np.ascontiguousarray(pts, dtype=np.float64)
        pts.setflags(write=False)
        ids = np.arange(pts.shape[0], dtype=np.int64)
        ids.setflags(write=False)
        object.__setattr__(self, "object_points", pts)
        object.__setattr__(self, "ids", ids)

    @property
    def spec(self) -> str:
        raise NotImplementedError

    @property
    def n_points(self) -> int:
        return int(self.object_points.shape[0])

    @property
    def partial_ok(self) -> bool:
        """Whether a detection may hold a subset of the points (coded targets)."""
        return False

    @property
    def orientation_unique(self) -> bool:
        """Whether the board's pattern fixes which point is which from any viewpoint.

        False for a target that looks the same after a rotation in its plane (a square
        chessboard, a chessboard whose corner counts are both even or both odd, a symmetric
        circle grid): its detections cannot be matched to ids without a convention, so they
        are flagged ``ambiguous``.
        """
        return True

    @property
    def front_view(self) -> np.ndarray:
        """(3, 3) ``cam_from_board`` rotation of a camera squarely facing the printed side,
        with the board upright (first point at the image's top-left)."""
        return np.eye(3)

    @property
    def outline(self) -> tuple[float, float, float, float]:
        """``(xmin, ymin, xmax, ymax)`` of the printed pattern in the board frame (the quiet
        white margin around it is not included)."""
        raise NotImplementedError

    def points(self, ids) -> np.ndarray:
        """Object points ``(k, 3)`` of the given point ids.

        Raises
        ------
        InputError
            An id outside ``0 .. n_points - 1``.
        """
        ids = np.asarray(ids)
        if ids.size and (not np.issubdtype(ids.dtype, np.integer)):
            raise InputError(f"point ids must be integers, got dtype {ids.dtype}")
        ids = ids.astype(np.int64).reshape(-1)
        bad = (ids < 0) | (ids >= self.n_points)
        if np.any(bad):
            raise InputError(
                f"point id {int(ids[bad][0])} is not on {self.spec} (ids 0..{self.n_points - 1})"
            )
        return self.object_points[ids]

    def __repr__(self) -> str:
        return f"Target({self.spec!r}, {self.n_points} points)"

    def __eq__(self, other) -> bool:
        return isinstance(other, Target) and other.spec == self.spec

    __hash__ = None


def _grid(cols: int, rows: int, dx: float, dy: float) -> np.ndarray:
    """Points ``(i dx, j dy, 0)`` row-major (``i`` fast)."""
    j, i = np.mgrid[0:rows, 0:cols]
    return np.stack([i.ravel() * dx, j.ravel() * dy, np.zeros(i.size)], axis=-1)


def _num(x: float) -> str:
    return repr(float(x))


@dataclass(frozen=True, eq=False)
class Chessboard(Target):
    """A chessboard of ``cols x rows`` inner corners and square side ``square``.

    Corner ``j cols + i`` is at ``(i square, j square, 0)`` (OpenCV's ordering). The square
    diagonally outside corner 0 is black, which fixes the orientation when ``cols + rows`` is odd
    and ``cols != rows``.
    """

    cols: int
    rows: int
    square: float

    def __post_init__(self):
        object.__setattr__(self, "kind", "chessboard")
        _check_count(self.cols, self.rows, 2, "chessboard inner corners")
        _check_size(self.square, "square size")
        self._set_points(_grid(self.cols, self.rows, self.square, self.square))

    @property
    def spec(self) -> str:
        return f"chessboard:{self.cols}x{self.rows}:{_num(self.square)}"

    @property
    def orientation_unique(self) -> bool:
        return self.cols != self.rows and (self.cols + self.rows) % 2 == 1

    @property
    def outline(self):
        s = self.square
        return (-s, -s, self.cols * s, self.rows * s)


@dataclass(frozen=True, eq=False)
class Charuco(Target):
    """OpenCV's ChArUco board of ``squares_x x squares_y`` squares.

    Chessboard corner ``j (squares_x - 1) + i`` is at ``((i + 1) square, (j + 1) square, 0)``,
    origin at the board's top-left outer corner (``cv2.aruco.CharucoBoard.getChessboardCorners``
    of OpenCV >= 4.6). Markers ``0, 1, ...`` fill the white squares row by row; with
    ``legacy=True`` the pattern of OpenCV < 4.6 (``setLegacyPattern``) is used, which differs
    for an even number of rows.
    """

    squares_x: int
    squares_y: int
    square: float
    marker: float
    dictionary: str
    legacy: bool = False

    def __post_init__(self):
        object.__setattr__(self, "kind", "charuco")
        _check_count(self.squares_x, self.squares_y, 3, "charuco squares")
        _check_size(self.square, "square size")
        _check_size(self.marker, "marker size")
        if self.marker >= self.square:
            raise InputError(
                f"charuco marker size {self.marker} must be smaller than the square size "
                f"{self.square}\n{GRAMMAR}"
            )
        if self.dictionary not in ARUCO_DICTIONARIES:
            raise InputError(
                f"unknown ArUco dictionary {self.dictionary!r}; valid: "
                f"{', '.join(ARUCO_DICTIONARIES)}\n{GRAMMAR}"
            )
        need = self.n_markers
        have = ARUCO_DICTIONARIES[self.dictionary][1]
        if need > have:
            raise InputError(
                f"a {self.squares_x}x{self.squares_y} ChArUco board needs {need} markers but "
                f"{self.dictionary} has {have}; choose a larger dictionary\n{GRAMMAR}"
            )
        g = _grid(self.squares_x - 1, self.squares_y - 1, self.square, self.square)
        g[:, :2] += self.square
        self._set_points(g)

    @property
    def n_markers(self) -> int:
        return (self.squares_x * self.squares_y) // 2

    @property
    def spec(self) -> str:
        tail = ":legacy" if self.legacy else ""
        return (
            f"charuco:{self.squares_x}x{self.squares_y}:{_num(self.square)}:"
            f"{_num(self.marker)}:{self.dictionary}{tail}"
        )

    @property
    def partial_ok(self) -> bool:
        return True

    @property
    def outline(self):
        return (0.0, 0.0, self.squares_x * self.square, self.squares_y * self.square)

    def marker_squares(self) -> np.ndarray:
        """``(n_markers, 2)`` integer ``(column, row)`` of the square holding each marker id.

        OpenCV puts markers in the squares where ``(row + column)`` is odd (the top-left
        square is black); the legacy pattern, for an even number of rows, starts with a marker
        in the top-left square instead.
        """
        r, c = np.mgrid[0 : self.squares_y, 0 : self.squares_x]
        parity = 0 if (self.legacy and self.squares_y % 2 == 0) else 1
        sel = ((r + c) % 2) == parity
        return np.stack([c[sel], r[sel]], axis=-1)


@dataclass(frozen=True, eq=False)
class CircleGrid(Target):
    """A symmetric or asymmetric circle grid (OpenCV's ``findCirclesGrid`` layouts).

    Symmetric: circle ``j cols + i`` at ``(i spacing, j spacing, 0)``. Asymmetric: ``cols``
    circles per row, ``rows`` rows; circle ``j cols + i`` at ``((2 i + j % 2) spacing,
    j spacing, 0)``, so ``spacing`` is the distance between rows and half the distance between
    neighbours in a row (OpenCV's tutorial convention). Circles are black on white with
    diameter ``diameter`` (default half the nearest-neighbour distance).
    """

    cols: int
    rows: int
    spacing: float
    asymmetric: bool = False

    def __post_init__(self):
        object.__setattr__(self, "kind", "circles")
        _check_count(self.cols, self.rows, 2, "circle grid")
        _check_size(self.spacing, "circle spacing")
        j, i = np.mgrid[0 : self.rows, 0 : self.cols]
        i, j = i.ravel(), j.ravel()
        if self.asymmetric:
            x = (2 * i + j % 2) * self.spacing
        else:
            x = i * self.spacing
        self._set_points(np.stack([x, j * self.spacing, np.zeros(i.size)], axis=-1))

    @property
    def spec(self) -> str:
        kind = "asymmetric" if self.asymmetric else "symmetric"
        return f"circles:{self.cols}x{self.rows}:{_num(self.spacing)}:{kind}"

    @property
    def diameter(self) -> float:
        nn = self.spacing * (np.sqrt(2.0) if self.asymmetric else 1.0)
        return 0.5 * nn

    @property
    def orientation_unique(self) -> bool:
        # Unique when no in-plane rotation by 90/180/270 degrees maps the point set onto itself.
        P = self.object_points[:, :2]
        c = 0.5 * (P.min(axis=0) + P.max(axis=0))
        key = {tuple(np.round((p - c) / self.spacing * 2).astype(int)) for p in P}
        for rot in ((-1, 0, 0, -1), (0, -1, 1, 0), (0, 1, -1, 0)):
            a, b, cc, d = rot
            q = {(a * x + b * y, cc * x + d * y) for x, y in key}
            if q == key:
                return False
        return True

    @property
    def outline(self):
        r = self.diameter
        P = self.object_points
        return (P[:, 0].min() - r, P[:, 1].min() - r, P[:, 0].max() + r, P[:, 1].max() + r)


@dataclass(frozen=True, eq=False)
class AprilGrid(Target):
    """Kalibr's AprilGrid: ``cols x rows`` tag36h11 tags of side ``tag_size`` separated by
    ``spacing_ratio * tag_size``; four points per tag (see the module docstring for the frame
    and numbering, which are Kalibr's)."""

    cols: int
    rows: int
    tag_size: float
    spacing_ratio: float

    def __post_init__(self):
        object.__setattr__(self, "kind", "aprilgrid")
        _check_count(self.cols, self.rows, 1, "aprilgrid tags")
        _check_size(self.tag_size, "tag size")
        if not (0.0 < self.spacing_ratio <= 1.0):
            raise InputError(
                f"aprilgrid spacing ratio must be in (0, 1] (gap / tag size, Kalibr's "
                f"tagSpacing), got {self.spacing_ratio}\n{GRAMMAR}"
            )
        if self.cols * self.rows > ARUCO_DICTIONARIES["DICT_APRILTAG_36h11"][1]:
            raise InputError(f"an AprilGrid holds at most 587 tag36h11 tags, got {self.n_tags}")
        r, c = np.mgrid[0 : 2 * self.rows, 0 : 2 * self.cols]
        r, c = r.ravel(), c.ravel()
        pitch = (1.0 + self.spacing_ratio) * self.tag_size
        x = (c // 2) * pitch + (c % 2) * self.tag_size
        y = (r // 2) * pitch + (r % 2) * self.tag_size
        self._set_points(np.stack([x, y, np.zeros(x.size)], axis=-1))

    @property
    def n_tags(self) -> int:
        return self.cols * self.rows

    @property
    def spec(self) -> str:
        return (
            f"aprilgrid:{self.cols}x{self.rows}:{_num(self.tag_size)}:{_num(self.spacing_ratio)}"
        )

    @property
    def partial_ok(self) -> bool:
        return True

    @property
    def front_view(self) -> np.ndarray:
        return np.diag([1.0, -1.0, -1.0])

    @property
    def outline(self):
        g = self.spacing_ratio * self.tag_size
        P = self.object_points
        return (-g, -g, P[:, 0].max() + g, P[:, 1].max() + g)

    def tag_point_ids(self, tag_ids) -> np.ndarray:
        """``(k, 4)`` point ids of tags ``tag_ids``, in OpenCV's marker corner order.

        OpenCV returns a marker's corners clockwise from the marker's own top-left as seen
        upright; on the upright printed board (y up) those are the tag's top-left, top-right,
        bottom-right and bottom-left corners.
        """
        t = np.asarray(tag_ids, dtype=np.int64).reshape(-1)
        i, j = t // self.cols, t % self.cols
        w = 2 * self.cols
        bl = (2 * i) * w + 2 * j
        tl = (2 * i + 1) * w + 2 * j
        return np.stack([tl, tl + 1, bl + 1, bl], axis=-1)


def _check_count(a: int, b: int, minimum: int, what: str) -> None:
    if a < minimum or b < minimum:
        raise InputError(f"{what} must be at least {minimum}x{minimum}, got {a}x{b}\n{GRAMMAR}")


def _check_size(x: float, what: str) -> None:
    if not (np.isfinite(x) and x > 0):
        raise InputError(f"{what} must be a positive number, got {x}\n{GRAMMAR}")


_DIMS = re.compile(r"^\s*(\d+)\s*[xX]\s*(\d+)\s*$")


def _dims(field_: str, spec: str) -> tuple[int, int]:
    m = _DIMS.match(field_)
    if not m:
        raise InputError(
            f"bad size {field_!r} in target spec {spec!r}: expected COLSxROWS\n{GRAMMAR}"
        )
    return int(m.group(1)), int(m.group(2))


def _float(field_: str, what: str, spec: str) -> float:
    try:
        return float(field_)
    except ValueError:
        raise InputError(
            f"bad {what} {field_!r} in target spec {spec!r}: expected a number\n{GRAMMAR}"
        ) from None


_FIELDS = {"chessboard": (3, 3), "charuco": (5, 6), "circles": (3, 4), "aprilgrid": (4, 4)}


def parse(spec) -> Target:
    """Build a target from its spec string (a :class:`Target` passes through).

    Parameters
    ----------
    spec : str or Target
        See the module docstring, e.g. ``"chessboard:9x6:0.025"``.

    Returns
    -------
    Target

    Raises
    ------
    InputError
        Unknown kind, wrong number of fields, malformed numbers; the message shows the grammar
        and an example.
    """
    if isinstance(spec, Target):
        return spec
    if not isinstance(spec, str):
        raise InputError(f"a target spec must be a string, got {type(spec).__name__}\n{GRAMMAR}")
    parts = [p.strip() for p in spec.strip().split(":")]
    kind = parts[0].lower()
    if kind not in _FIELDS:
        raise InputError(f"unknown target kind {parts[0]!r} in {spec!r}\n{GRAMMAR}")
    lo, hi = _FIELDS[kind]
    if not (lo <= len(parts) <= hi):
        want = str(lo) if lo == hi else f"{lo} or {hi}"
        raise InputError(
            f"target spec {spec!r} has {len(parts)} fields, {kind} takes {want}\n{GRAMMAR}"
        )
    a, b = _dims(parts[1], spec)
    if kind == "chessboard":
        return Chessboard(a, b, _float(parts[2], "square size", spec))
    if kind == "charuco":
        legacy = False
        if len(parts) == 6:
            if parts[5].lower() != "legacy":
                raise InputError(
                    f"the 6th charuco field must be 'legacy', got {parts[5]!r}\n{GRAMMAR}"
                )
            legacy = True
        d = parts[4]
        names = {n.upper(): n for n in ARUCO_DICTIONARIES}
        d = names.get(d.upper(), d)
        return Charuco(
            a, b, _float(parts[2], "square size", spec), _float(parts[3], "marker size", spec), d,
            legacy,
        )
    if kind == "circles":
        asym = False
        if len(parts) == 4:
            flag = parts[3].lower()
            if flag not in ("asymmetric", "symmetric"):
                raise InputError(
                    f"the 4th circles field must be 'symmetric' or 'asymmetric', got "
                    f"{parts[3]!r}\n{GRAMMAR}"
                )
            asym = flag == "asymmetric"
        return CircleGrid(a, b, _float(parts[2], "spacing", spec), asym)
    size = _float(parts[2], "tag size", spec)
    return AprilGrid(a, b, size, _float(parts[3], "spacing ratio", spec))

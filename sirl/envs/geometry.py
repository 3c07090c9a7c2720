"""Small, pure, vectorised geometry helpers used by the town simulation.

Coordinates follow highway-env: x to the right, y *down* on screen, headings in
radians measured from +x towards +y. The lateral axis of a heading ``h`` is
``(-sin h, cos h)``, i.e. positive lateral offsets are on the driver's right.
All lengths are in metres.
"""

from __future__ import annotations

import numpy as np


def wrap_to_pi(angle: np.ndarray | float) -> np.ndarray | float:
    """Wrap angles [rad] to [-pi, pi)."""
    w = (np.asarray(angle) + np.pi) % (2 * np.pi) - np.pi
    # the modulo of a tiny negative number can round up to exactly 2 pi
    return np.where(w >= np.pi, w - 2 * np.pi, w)


def to_local(dx: np.ndarray, dy: np.ndarray, heading: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    """Rotate world offsets ``(dx, dy)`` into the frame of ``heading``.

    Returns ``(longitudinal, lateral)`` with lateral positive to the right.
    """
    c, s = np.cos(heading), np.sin(heading)
    return dx * c + dy * s, -dx * s + dy * c


def rectangle_corners(x, y, heading, length, width) -> np.ndarray:
    """Corners of oriented rectangles, shape ``(..., 4, 2)``."""
    x, y, heading, length, width = np.broadcast_arrays(
        *(np.asarray(a, dtype=float) for a in (x, y, heading, length, width))
    )
    c, s = np.cos(heading), np.sin(heading)
    hl, hw = length / 2, width / 2
    signs = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]], dtype=float)
    lon = signs[:, 0] * hl[..., None]
    lat = signs[:, 1] * hw[..., None]
    cx = x[..., None] + lon * c[..., None] - lat * s[..., None]
    cy = y[..., None] + lon * s[..., None] + lat * c[..., None]
    return np.stack([cx, cy], axis=-1)


def rectangles_overlap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Separating-axis test between oriented rectangles.

    ``a`` and ``b`` are corner arrays of shape ``(..., 4, 2)`` that broadcast
    against each other. Returns a boolean array of the broadcast shape: True
    where the rectangles intersect (touching counts as overlap).
    """
    a, b = np.broadcast_arrays(a, b)
    overlap = np.ones(a.shape[:-2], dtype=bool)
    for poly in (a, b):
        for i in range(2):  # two independent edge normals per rectangle
            edge = poly[..., i + 1, :] - poly[..., i, :]
            axis = np.stack([-edge[..., 1], edge[..., 0]], axis=-1)
            pa = np.einsum("...kj,...j->...k", a, axis)
            pb = np.einsum("...kj,...j->...k", b, axis)
            overlap &= (pa.max(-1) >= pb.min(-1)) & (pb.max(-1) >= pa.min(-1))
    return overlap


def segment_hits_rectangle(p0: np.ndarray, p1: np.ndarray, rect) -> np.ndarray:
    """Whether segments ``p0 -> p1`` cross oriented rectangles.

    ``p0``, ``p1``: ``(..., 2)``; ``rect``: ``(x, y, heading, length, width)``
    arrays broadcasting against the segments' leading shape. Liang-Barsky
    clipping in each rectangle's own frame.
    """
    x, y, heading, length, width = rect
    d0 = to_local(p0[..., 0] - x, p0[..., 1] - y, heading)
    d1 = to_local(p1[..., 0] - x, p1[..., 1] - y, heading)
    t_lo = np.zeros(np.broadcast(d0[0], d1[0]).shape)
    t_hi = np.ones_like(t_lo)
    for a0, a1, half in ((d0[0], d1[0], np.asarray(length) / 2), (d0[1], d1[1], np.asarray(width) / 2)):
        delta = a1 - a0
        with np.errstate(divide="ignore", invalid="ignore"):
            ta = (-half - a0) / delta
            tb = (half - a0) / delta
        t_enter = np.where(delta != 0, np.minimum(ta, tb), -np.inf)
        t_exit = np.where(delta != 0, np.maximum(ta, tb), np.inf)
        inside = np.abs(a0) <= half
        t_enter = np.where((delta == 0) & ~inside, np.inf, t_enter)
        t_lo = np.maximum(t_lo, t_enter)
        t_hi = np.minimum(t_hi, t_exit)
    return t_lo <= t_hi


class Polyline:
    """A densely sampled curve with arc length, for fast projection.

    ``points``: ``(n, 2)`` samples, ``heading``: ``(n,)``, ``s``: ``(n,)``
    cumulative arc length [m] starting at 0.
    """

    def __init__(self, points: np.ndarray, heading: np.ndarray) -> None:
        self.points = np.asarray(points, dtype=float)
        self.heading = np.asarray(heading, dtype=float)
        seg = np.linalg.norm(np.diff(self.points, axis=0), axis=1)
        self.s = np.concatenate([[0.0], np.cumsum(seg)])
        self.length = float(self.s[-1])
        self._heading_unwrapped = np.unwrap(self.heading)

    def at(self, s: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Position ``(..., 2)`` and heading at arc lengths ``s`` (clipped to the ends)."""
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.length)
        x = np.interp(s, self.s, self.points[:, 0])
        y = np.interp(s, self.s, self.points[:, 1])
        h = np.interp(s, self.s, self._heading_unwrapped)
        return np.stack([x, y], axis=-1), wrap_to_pi(h)

    def project(
        self, point: np.ndarray, hint: int = 0, back: int = 20, ahead: int = 80
    ) -> tuple[float, float, float, int]:
        """Project one point on the curve near sample ``hint``.

        Searches samples in ``[hint - back, hint + ahead]`` and projects on the
        best adjacent segment. Returns ``(s, lateral, heading, index)``; lateral
        is signed, positive to the right of the direction of travel.
        """
        lo = max(hint - back, 0)
        hi = min(hint + ahead, len(self.points) - 1)
        window = self.points[lo : hi + 1]
        d2 = np.sum((window - point) ** 2, axis=1)
        i = lo + int(np.argmin(d2))
        j = min(i, len(self.points) - 2)
        if i > 0 and j == i:
            # choose the segment (i-1, i) or (i, i+1) whose projection is inside
            a, b = self.points[i], self.points[i + 1]
            if np.dot(point - a, b - a) < 0:
                j = i - 1
        a, b = self.points[j], self.points[j + 1]
        ab = b - a
        seg_len = float(np.hypot(ab[0], ab[1])) or 1e-9
        t = float(np.clip(np.dot(point - a, ab) / seg_len**2, 0.0, 1.0))
        s = float(self.s[j] + t * seg_len)
        rel = point - (a + t * ab)
        heading = float(np.arctan2(ab[1], ab[0]))
        lateral = float(-rel[0] * np.sin(heading) + rel[1] * np.cos(heading))
        return s, lateral, heading, i

    def project_many(
        self, points: np.ndarray, s_lo: float, s_hi: float, max_distance: float = np.inf
    ) -> tuple[np.ndarray, np.ndarray]:
        """Route-frame coordinates of many points, searching samples with ``s_lo <= s < s_hi``.

        Returns ``(s, lateral)`` per point: the nearest sample's arc length refined along its
        tangent (by at most one sample step) and the signed lateral offset, positive to the right.
        Points farther than ``max_distance`` [m] from every sample of the window are NaN.
        """
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        lo, hi = np.searchsorted(self.s, [s_lo, s_hi])
        hi = min(max(hi, lo + 1), len(self.s))
        lo = min(lo, len(self.s) - 1)
        if not len(points):
            return np.zeros(0), np.zeros(0)
        win = self.points[lo:hi]
        d2 = ((points[:, None, :] - win[None, :, :]) ** 2).sum(-1)
        k = np.argmin(d2, axis=1)
        h = self.heading[lo + k]
        rel = points - win[k]
        lateral = -rel[:, 0] * np.sin(h) + rel[:, 1] * np.cos(h)
        step = self.length / max(len(self.s) - 1, 1)
        along = np.clip(rel[:, 0] * np.cos(h) + rel[:, 1] * np.sin(h), -step, step)
        far = d2[np.arange(len(points)), k] > max_distance**2
        return np.where(far, np.nan, self.s[lo + k] + along), np.where(far, np.nan, lateral)

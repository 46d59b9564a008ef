"""The simulated object's geometry: a silhouette's outline and its convex pieces.

MuJoCo collides convex geometry only (a mesh geom is replaced by its convex
hull), so a non-convex silhouette extruded into a prism must be cut into convex
pieces first. For a polygon this can be done exactly: ear clipping gives a
triangulation, and the Hertel-Mehlhorn merge (Hertel & Mehlhorn, "Fast
triangulation of simple polygons", FCT 1983) removes every diagonal whose
removal keeps both sides convex, leaving at most four times the fewest convex
pieces. Unlike an approximate 3D decomposition (CoACD) or a signed-distance
collider, the pieces' union is the polygon itself, so a thin handle survives by
construction (``tests/physics`` checks the areas).

Coordinates are the planner's grid ``(x, y)`` in cells until :mod:`.scene`
scales them to metres.
"""

from __future__ import annotations

import cv2
import numpy as np

from mabgrasp.errors import ShapeError

#: Upsampling of the SDF grid before the outline is traced (sub-cell outline).
_UPSAMPLE = 4


def signed_area(poly: np.ndarray) -> float:
    """Shoelace area of a closed polygon, positive when counter-clockwise.

    Parameters
    ----------
    poly : (n, 2) float
    """
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def outline(sdf: np.ndarray, tolerance: float = 0.3) -> np.ndarray:
    """The outline of the zero level set of an SDF grid, as a simple polygon.

    The grid is upsampled bilinearly, the largest outer contour of ``sdf < 0``
    traced (OpenCV) and simplified by Douglas-Peucker at ``tolerance`` cells.

    Parameters
    ----------
    sdf : (M, M) float
        Signed distance in cells, ``sdf[y, x]``, negative inside.
    tolerance : float
        Largest distance (cells) the simplified outline may stray from the traced one.

    Returns
    -------
    (n, 2) float64
        Vertices ``(x, y)`` in grid cells, counter-clockwise (positive signed
        area in the ``(x, y)`` frame), no repeated closing vertex.

    Raises
    ------
    ShapeError
        The SDF has no inside, or its outline degenerates to fewer than 3 vertices.
    """
    m = sdf.shape[0]
    big = cv2.resize(
        np.asarray(sdf, dtype=np.float32),
        (m * _UPSAMPLE, m * _UPSAMPLE),
        interpolation=cv2.INTER_LINEAR,
    )
    mask = (big < 0).astype(np.uint8)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        raise ShapeError("the shape has no inside to simulate")
    c = max(contours, key=cv2.contourArea)
    c = cv2.approxPolyDP(c, tolerance * _UPSAMPLE, True).reshape(-1, 2).astype(np.float64)
    # cv2.resize samples pixel centres: big pixel i sits at grid (i + 0.5) / s - 0.5.
    poly = (c + 0.5) / _UPSAMPLE - 0.5
    if poly.shape[0] < 3 or abs(signed_area(poly)) < 1e-9:
        raise ShapeError("the shape's outline is degenerate")
    if signed_area(poly) < 0:
        poly = poly[::-1].copy()
    return poly


def _cross(o: np.ndarray, a: np.ndarray, b: np.ndarray):
    """z of (a - o) x (b - o), broadcast over rows."""
    return (a[..., 0] - o[..., 0]) * (b[..., 1] - o[..., 1]) - (a[..., 1] - o[..., 1]) * (
        b[..., 0] - o[..., 0]
    )


def triangulate(poly: np.ndarray) -> list[tuple[int, int, int]]:
    """Ear-clipping triangulation of a simple counter-clockwise polygon.

    Parameters
    ----------
    poly : (n, 2) float

    Returns
    -------
    list of (i, j, k)
        ``n - 2`` triangles as vertex indices, each counter-clockwise.

    Raises
    ------
    ShapeError
        No ear is found (the polygon self-intersects).
    """
    idx = list(range(poly.shape[0]))
    tris: list[tuple[int, int, int]] = []
    guard = 0
    while len(idx) > 3:
        n = len(idx)
        found = False
        pts = poly[idx]
        for i in range(n):
            a, b, c = idx[i - 1], idx[i], idx[(i + 1) % n]
            if _cross(poly[a], poly[b], poly[c]) <= 1e-12:
                continue  # reflex or flat corner: not an ear
            others = pts[[j for j in range(n) if idx[j] not in (a, b, c)]]
            if others.size:
                inside = (
                    (_cross(poly[a], poly[b], others) >= -1e-12)
                    & (_cross(poly[b], poly[c], others) >= -1e-12)
                    & (_cross(poly[c], poly[a], others) >= -1e-12)
                )
                if inside.any():
                    continue
            tris.append((a, b, c))
            del idx[i]
            found = True
            break
        if not found:
            # Only collinear corners are left: drop the flattest one.
            flat = [
                abs(_cross(poly[idx[i - 1]], poly[idx[i]], poly[idx[(i + 1) % n]]))
                for i in range(n)
            ]
            del idx[int(np.argmin(flat))]
            guard += 1
            if guard > poly.shape[0]:
                raise ShapeError("the outline self-intersects: no triangulation")
    if _cross(poly[idx[0]], poly[idx[1]], poly[idx[2]]) > 1e-12:
        tris.append((idx[0], idx[1], idx[2]))
    return tris


def _is_convex(poly: np.ndarray, piece: list[int]) -> bool:
    p = poly[piece]
    return bool(np.all(_cross(np.roll(p, 1, axis=0), p, np.roll(p, -1, axis=0)) >= -1e-9))


def _merge(a: list[int], b: list[int]) -> list[int] | None:
    """The union of two CCW pieces sharing one edge, or None if they share none."""
    na = len(a)
    for i in range(na):
        u, v = a[i], a[(i + 1) % na]
        if u in b:
            j = b.index(u)
            if b[j - 1] == v:  # b has the edge v -> u
                # a from v round to u, then b from u round to v, without repeats.
                ra = a[(i + 1) :] + a[: i + 1]  # starts at v, ends at u
                jb = b.index(u)
                rb = b[jb:] + b[:jb]  # starts at u, ends at v
                return ra + rb[1:-1]
    return None


def convex_pieces(poly: np.ndarray) -> list[np.ndarray]:
    """Exact convex decomposition of a simple polygon (Hertel-Mehlhorn).

    Parameters
    ----------
    poly : (n, 2) float
        Counter-clockwise, as :func:`outline` gives it.

    Returns
    -------
    list of (m_i, 2) float64
        Convex counter-clockwise pieces whose union is ``poly`` and whose areas
        sum to its area.
    """
    pieces = [list(t) for t in triangulate(poly)]
    merged = True
    while merged:
        merged = False
        for i in range(len(pieces)):
            for j in range(i + 1, len(pieces)):
                m = _merge(pieces[i], pieces[j])
                if m is not None and _is_convex(poly, m):
                    pieces[i] = m
                    del pieces[j]
                    merged = True
                    break
            if merged:
                break
    out = []
    for p in pieces:
        pts = poly[p]
        # Drop collinear vertices: MuJoCo's hull needs none and they cost nothing to lose.
        keep = np.abs(_cross(np.roll(pts, 1, axis=0), pts, np.roll(pts, -1, axis=0))) > 1e-12
        out.append(pts[keep] if keep.sum() >= 3 else pts)
    return out

"""Sensor fields of view as polyhedral cones: face normals, edge rays, their rotation."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from safefly.radar.scan import SensorSpec


@dataclass(frozen=True)
class Pyramids:
    """Field-of-view cones of all sensors in one frame.

    Attributes
    ----------
    normals : ndarray, shape (S, 4, 3)
        Outward unit normals ``a_j`` of the four bounding planes (``a_j·x <= 0``
        inside).
    edges : ndarray, shape (S, 4, 3)
        Unit direction vectors of the four edge rays.
    gram : ndarray, shape (S, 4, 4)
        ``gram[s, j, i] = a_j·a_i`` (rotation invariant; computed when not given).
    both : ndarray, shape (2, S, 4, 3)
        ``normals`` and ``edges`` stacked (computed when not given), so that a
        rotation or a dot product with all of them is one matrix product.
    """

    normals: np.ndarray
    edges: np.ndarray
    gram: np.ndarray = field(default=None, repr=False, compare=False)  # type: ignore[assignment]
    both: np.ndarray = field(default=None, repr=False, compare=False)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        if self.gram is None:
            g = np.einsum("sjc,sic->sji", self.normals, self.normals)
            g.setflags(write=False)
            object.__setattr__(self, "gram", g)
        if self.both is None:
            object.__setattr__(self, "both", np.stack([self.normals, self.edges]))

    def rotated(self, rotation: np.ndarray) -> Pyramids:
        """The same pyramids expressed in another frame, ``x' = rotation @ x``."""
        both = self.both @ rotation.T
        return Pyramids(both[0], both[1], self.gram, both)


def sensor_axes(boresight: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Width and height axes ``(l, w)`` of a sensor, each unit and ⟂ to the boresight.

    For a horizontal boresight ``l`` is horizontal (to the left of the
    boresight) and ``w`` is body ``z``; for a vertical boresight ``l`` is body
    ``y`` and ``w = b × l``.
    """
    b = np.asarray(boresight, dtype=float)
    b = b / np.linalg.norm(b)
    z = np.array([0.0, 0.0, 1.0])
    if np.linalg.norm(np.cross(b, z)) < 1e-9:
        ell = np.array([0.0, 1.0, 0.0])
    else:
        ell = np.cross(z, b)
        ell /= np.linalg.norm(ell)
    w = np.cross(b, ell)
    return ell, w


def build_pyramids(specs: tuple[SensorSpec, ...]) -> Pyramids:
    """Body-frame planes and edge rays of every sensor's pyramid.

    The pyramid of a sensor with boresight ``b`` and axes ``(l, w)`` (see
    :func:`sensor_axes`) is ``|x·l| <= tan(half_width) x·b`` and
    ``|x·w| <= tan(half_height) x·b``.
    """
    normals = np.empty((len(specs), 4, 3))
    edges = np.empty((len(specs), 4, 3))
    for i, spec in enumerate(specs):
        b = np.asarray(spec.boresight, dtype=float)
        b = b / np.linalg.norm(b)
        ell, w = sensor_axes(b)
        tw, th = np.tan(spec.half_width), np.tan(spec.half_height)
        planes = [ell - tw * b, w - th * b, -ell - tw * b, -w - th * b]
        normals[i] = [p / np.linalg.norm(p) for p in planes]
        corners = [
            b + tw * ell + th * w,
            b - tw * ell + th * w,
            b - tw * ell - th * w,
            b + tw * ell - th * w,
        ]
        edges[i] = [c / np.linalg.norm(c) for c in corners]
    normals.setflags(write=False)
    edges.setflags(write=False)
    return Pyramids(normals, edges)

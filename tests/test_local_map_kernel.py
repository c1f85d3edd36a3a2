"""The local map's compiled free-space test against its numpy formulation.

``_seen_free`` decides which points some keyframe saw as free space. The reference below
is the vectorised formulation (two einsums, a norm and the face tests); the kernel sums
the same products in the order numpy's einsum sums them for C-contiguous operands, so
the decisions must agree point for point, also for points drawn right on the faces'
band, on a sensor's free range, at the drone itself and around the reach within which
``LocalMap._carve`` looks at points.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from safefly.hybrid.local_map import _ANGLE_BAND, _seen_free, _SensorGeometry
from safefly.radar import RadarConfig, sensor_specs
from safefly.state import rotation_zxy

GEOMETRY = _SensorGeometry.of(sensor_specs(RadarConfig(up_down=True)))
TOL = 0.3


def reference(q, pos, rot, seen, normals, reach2):
    diff = q[None, :, :] - pos[:, None, :]
    near = np.sum(diff**2, axis=2) < reach2  # (K, N), as LocalMap._carve selected points
    rel = np.einsum("knj,kji->kni", diff, rot)
    dist = np.linalg.norm(rel, axis=2)
    side = np.einsum("knc,sjc->knsj", rel, normals)
    inside = np.all(side <= -_ANGLE_BAND * dist[..., None, None], axis=3)
    free = inside & (dist[..., None] < seen[:, None, :] - TOL) & near[..., None]
    return free.any(axis=(0, 2))


angle = st.floats(-math.pi, math.pi, allow_nan=False)
reading = st.one_of(
    st.sampled_from([-math.inf, math.inf, 0.0, TOL, 5.0]),
    st.floats(0.0, 5.0, allow_nan=False),
)


@st.composite
def cases(draw: st.DrawFn):
    n_pose = draw(st.integers(0, 4))
    n_sens = len(GEOMETRY.sensors)
    pos = np.array([[draw(st.floats(-5.0, 25.0)) for _ in range(3)] for _ in range(n_pose)])
    pos = pos.reshape(n_pose, 3)
    rot = np.array([rotation_zxy(np.array([draw(angle) for _ in range(3)])) for _ in pos])
    rot = rot.reshape(n_pose, 3, 3)
    seen = np.array([[draw(reading) for _ in range(n_sens)] for _ in range(n_pose)])
    seen = seen.reshape(n_pose, n_sens)
    points = []
    for _ in range(draw(st.integers(0, 30))):
        if n_pose and draw(st.booleans()):
            # on a face's band or on a free range, seen from one of the poses
            k = draw(st.integers(0, n_pose - 1))
            s = draw(st.integers(0, n_sens - 1))
            f = draw(st.integers(0, 3))
            normal = GEOMETRY.normals[s, f]
            bore = np.asarray(GEOMETRY.sensors[s].boresight, dtype=float)
            depth = math.sin(_ANGLE_BAND) * draw(st.sampled_from([0.0, 1.0, 1.0 + 1e-12]))
            u = bore - normal * (normal @ bore + depth)
            u /= np.linalg.norm(u)
            r = draw(st.sampled_from([0.0, seen[k, s] - TOL]) | st.floats(0.0, 6.0))
            r = r if math.isfinite(r) else 1.0
            points.append(pos[k] + rot[k] @ (u * r))
        else:
            points.append([draw(st.floats(-5.0, 25.0)) for _ in range(3)])
    q = np.array(points, dtype=float).reshape(-1, 3)
    reach = draw(st.sampled_from([math.inf, 0.0, 2.0, 5.0]) | st.floats(0.0, 8.0))
    return q, pos, rot, seen, reach * reach


@settings(max_examples=300, deadline=None)
@given(cases())
def test_the_kernel_decides_as_the_einsum_formulation(case) -> None:
    q, pos, rot, seen, reach2 = case
    want = reference(q, pos, rot, seen, GEOMETRY.normals, reach2)
    got = _seen_free(q, pos, rot, seen, GEOMETRY.normals, _ANGLE_BAND, TOL, reach2)
    assert got.dtype == np.bool_ and got.shape == (len(q),)
    assert np.array_equal(got, want)

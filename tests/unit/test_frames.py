"""Property tests of the frame helpers (quaternions w first, NED/FRD, ZYX Euler)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from sav_offboard.frames import (
    GRAVITY_M_S2,
    euler_to_quat,
    quat_conjugate,
    quat_multiply,
    quat_normalize,
    quat_rotate,
    quat_to_euler,
    quat_to_rotmat,
    wrap_pi,
)

PROPS = settings(max_examples=150, derandomize=True, database=None, deadline=None)

unit = st.floats(-1.0, 1.0, allow_nan=False)
raw_quats = (
    st.tuples(unit, unit, unit, unit).map(np.array).filter(lambda q: np.linalg.norm(q) > 0.1)
)
quats = raw_quats.map(quat_normalize)
vectors = st.tuples(*[st.floats(-100.0, 100.0, allow_nan=False)] * 3).map(np.array)
angles = st.floats(-math.pi, math.pi, allow_nan=False)
pitches = st.floats(-math.pi / 2 + 1e-3, math.pi / 2 - 1e-3, allow_nan=False)
IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


def rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


@PROPS
@given(raw_quats)
def test_normalize_gives_unit_norm_and_keeps_direction(q):
    n = quat_normalize(q)
    assert np.linalg.norm(n) == pytest.approx(1.0)
    assert n * np.linalg.norm(q) == pytest.approx(q)


@pytest.mark.parametrize(
    "bad", [np.zeros(4), np.array([math.nan, 0, 0, 1]), np.array([math.inf, 0, 0, 0])]
)
def test_normalize_refuses_no_direction(bad):
    with pytest.raises(ValueError):
        quat_normalize(bad)


@PROPS
@given(quats)
def test_rotation_matrix_is_proper_orthonormal(q):
    r = quat_to_rotmat(q)
    assert r @ r.T == pytest.approx(np.eye(3), abs=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)
    assert quat_to_rotmat(-q) == pytest.approx(r)  # double cover
    assert quat_to_rotmat(quat_conjugate(q)) == pytest.approx(r.T, abs=1e-12)


@PROPS
@given(quats, quats, quats)
def test_product_is_associative_and_composes_rotations(a, b, c):
    assert quat_multiply(quat_multiply(a, b), c) == pytest.approx(
        quat_multiply(a, quat_multiply(b, c)), abs=1e-12
    )
    assert quat_to_rotmat(quat_multiply(a, b)) == pytest.approx(
        quat_to_rotmat(a) @ quat_to_rotmat(b), abs=1e-12
    )
    assert np.linalg.norm(quat_multiply(a, b)) == pytest.approx(1.0)


@PROPS
@given(quats)
def test_conjugate_is_the_inverse(q):
    assert quat_multiply(q, quat_conjugate(q)) == pytest.approx(IDENTITY, abs=1e-12)
    assert quat_multiply(IDENTITY, q) == pytest.approx(q)
    assert quat_multiply(q, IDENTITY) == pytest.approx(q)


@PROPS
@given(quats, vectors)
def test_rotate_is_the_sandwich_product(q, v):
    sandwich = quat_multiply(quat_multiply(q, np.concatenate([[0.0], v])), quat_conjugate(q))
    assert sandwich[0] == pytest.approx(0.0, abs=1e-9)
    assert quat_rotate(q, v) == pytest.approx(sandwich[1:], abs=1e-9)
    assert np.linalg.norm(quat_rotate(q, v)) == pytest.approx(np.linalg.norm(v), abs=1e-9)


@PROPS
@given(angles, pitches, angles)
def test_euler_is_zyx_and_round_trips(roll, pitch, yaw):
    q = euler_to_quat(roll, pitch, yaw)
    assert np.linalg.norm(q) == pytest.approx(1.0)
    assert quat_to_rotmat(q) == pytest.approx(rz(yaw) @ ry(pitch) @ rx(roll), abs=1e-12)
    r2, p2, y2 = quat_to_euler(q)
    # near the pitch singularity roll and yaw trade off; compare the rotation instead
    assert quat_to_rotmat(euler_to_quat(r2, p2, y2)) == pytest.approx(quat_to_rotmat(q), abs=1e-6)
    assume(abs(pitch) < math.pi / 2 - 0.05)
    assert wrap_pi(r2 - roll) == pytest.approx(0.0, abs=1e-9)
    assert p2 == pytest.approx(pitch, abs=1e-9)
    assert wrap_pi(y2 - yaw) == pytest.approx(0.0, abs=1e-9)


@PROPS
@given(quats)
def test_quat_to_euler_to_quat_is_the_same_rotation(q):
    # at pitch +-90 deg exactly (gimbal lock) only roll +- yaw is defined: kept out here
    assume(abs(quat_to_rotmat(q)[2, 0]) < 0.999)
    back = euler_to_quat(*quat_to_euler(q))
    assert abs(float(np.dot(back, q))) == pytest.approx(1.0, abs=1e-6)


def test_ned_frd_sign_conventions():
    # yaw +90 deg: the nose (FRD x) points east
    assert quat_rotate(euler_to_quat(0, 0, math.pi / 2), [1, 0, 0]) == pytest.approx(
        [0, 1, 0], abs=1e-12
    )
    # roll +: the right wing (FRD y) goes down (NED z +)
    assert quat_rotate(euler_to_quat(0.3, 0, 0), [0, 1, 0])[2] > 0
    # pitch +: the nose goes up (NED z -)
    assert quat_rotate(euler_to_quat(0, 0.3, 0), [1, 0, 0])[2] < 0
    # level: the body z axis is down, so thrust (-z body) points up
    assert quat_rotate(IDENTITY, [0, 0, -1]) == pytest.approx([0, 0, -1])
    assert pytest.approx(9.80665) == GRAVITY_M_S2


@PROPS
@given(st.floats(-1e4, 1e4, allow_nan=False))
def test_wrap_pi_range_and_equivalence(a):
    w = wrap_pi(a)
    assert -math.pi <= w < math.pi
    k = (a - w) / (2 * math.pi)
    assert k == pytest.approx(round(k), abs=1e-6)

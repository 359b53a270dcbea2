"""Rigid transforms and a tf2-style transform buffer.

Quaternions are (x, y, z, w) as in ``geometry_msgs/msg/Quaternion``; rotation matrices are (3, 3)
float64; homogeneous transforms are (4, 4) float64 mapping points of a *source* frame into a
*target* frame (``p_target = T @ p_source``). A :class:`~stereoviz.types.Transform` is the pose of
``child`` in ``parent``, i.e. the matrix ``T_parent_child``, exactly as ``TransformStamped``.

:class:`TfBuffer` mirrors tf2's ``lookupTransform(target, source, time)``: static links are
timeless, dynamic links are interpolated (linear translation, SLERP rotation) between the two
samples that bracket the requested stamp, and a stamp outside a link's samples by more than
``max_extrapolation_ns`` is an error instead of a silent guess.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterable

import numpy as np

from stereoviz.errors import RecordingError, RecordingWarning
from stereoviz.types import Odometry, Transform

__all__ = [
    "ConnectivityError",
    "ExtrapolationError",
    "MAX_TRANSLATION_M",
    "UnknownFrameError",
    "TfBuffer",
    "TransformError",
    "compose",
    "invert_transform",
    "make_transform",
    "matrix_from_transform",
    "matrix_to_quaternion",
    "quaternion_from_euler",
    "quaternion_from_yaw",
    "quaternion_to_matrix",
    "slerp",
    "transform_from_odometry",
    "transform_points",
    "yaw_from_quaternion",
]


#: Largest translation (m) a TF link may have: ECEF and UTM coordinates are < 1e7 m.
MAX_TRANSLATION_M = 1e9


class TransformError(RecordingError):
    """A TF lookup cannot be answered from the transforms the recording holds."""


class UnknownFrameError(TransformError):
    """A frame is unknown to the buffer (tf2 ``LookupException``)."""


class ConnectivityError(TransformError):
    """Both frames are known but lie in different trees (tf2 ``ConnectivityException``)."""


class ExtrapolationError(TransformError):
    """The stamp lies outside a dynamic link's samples by more than the tolerance."""


# --------------------------------------------------------------------------------------------
# Quaternions and matrices
# --------------------------------------------------------------------------------------------


def _as_quaternions(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    if q.shape[-1:] != (4,):
        raise ValueError(f"quaternion: expected shape (..., 4) as (x, y, z, w), got {q.shape}")
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(~np.isfinite(norm)) or np.any(norm < 1e-12):
        raise ValueError("quaternion: expected a finite, non-zero quaternion, got norm 0 or NaN")
    return q / norm


def quaternion_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a quaternion.

    ``q``: (4,) or (N, 4) (x, y, z, w), normalised here. Returns (3, 3) or (N, 3, 3) float64.
    """
    q = np.asarray(q, dtype=np.float64)
    if q.shape == (4,):
        return _matrix_of_one(*(float(v) for v in q))
    q = _as_quaternions(q)
    x, y, z, w = (q[..., i] for i in range(4))
    r = np.empty(q.shape[:-1] + (3, 3))
    r[..., 0, 0] = 1 - 2 * (y * y + z * z)
    r[..., 0, 1] = 2 * (x * y - z * w)
    r[..., 0, 2] = 2 * (x * z + y * w)
    r[..., 1, 0] = 2 * (x * y + z * w)
    r[..., 1, 1] = 1 - 2 * (x * x + z * z)
    r[..., 1, 2] = 2 * (y * z - x * w)
    r[..., 2, 0] = 2 * (x * z - y * w)
    r[..., 2, 1] = 2 * (y * z + x * w)
    r[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return r


def _matrix_of_one(x: float, y: float, z: float, w: float) -> np.ndarray:
    # Plain floats: numpy's per-call overhead dominates for a single quaternion (~10x).
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not (n > 1e-12 and math.isfinite(n)):
        raise ValueError("quaternion: expected a finite, non-zero quaternion, got norm 0 or NaN")
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _slerp_one(a: list[float], b: list[float], t: float) -> np.ndarray:
    na = math.sqrt(sum(v * v for v in a))
    nb = math.sqrt(sum(v * v for v in b))
    if not (na > 1e-12 and nb > 1e-12 and math.isfinite(na + nb)):
        raise ValueError("quaternion: expected a finite, non-zero quaternion, got norm 0 or NaN")
    a = [v / na for v in a]
    b = [v / nb for v in b]
    dot = sum(u * v for u, v in zip(a, b, strict=True))
    if dot < 0:
        b, dot = [-v for v in b], -dot
    theta = math.acos(min(dot, 1.0))
    st = math.sin(theta)
    if st < 1e-6:
        wa, wb = 1.0 - t, t
    else:
        wa, wb = math.sin((1.0 - t) * theta) / st, math.sin(t * theta) / st
    out = [wa * u + wb * v for u, v in zip(a, b, strict=True)]
    n = math.sqrt(sum(v * v for v in out))
    return np.array([v / n for v in out])


def matrix_to_quaternion(r: np.ndarray) -> np.ndarray:
    """Quaternion (x, y, z, w) of a (3, 3) rotation matrix (or the rotation block of a (4, 4)).

    Returns (4,) float64 with ``w >= 0`` (the two signs are the same rotation). Uses Shepperd's
    method, branching on the largest diagonal term so it stays accurate near 180 degrees.
    """
    m = np.asarray(r, dtype=np.float64)
    if m.shape == (4, 4):
        m = m[:3, :3]
    if m.shape != (3, 3):
        raise ValueError(f"rotation matrix: expected shape (3, 3) or (4, 4), got {m.shape}")
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s]
    out = np.asarray(q)
    out /= np.linalg.norm(out)
    return -out if out[3] < 0 else out


def quaternion_from_euler(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Quaternion (x, y, z, w) of fixed-axis roll (x), pitch (y), yaw (z) in radians, as tf2's
    ``Quaternion.setRPY`` (R = Rz(yaw) Ry(pitch) Rx(roll)). Returns (4,) float64."""
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return np.array(
        [
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy,
        ]
    )


def quaternion_from_yaw(yaw: float) -> np.ndarray:
    """Quaternion (x, y, z, w) of a rotation by ``yaw`` radians about +z. Returns (4,) float64."""
    return np.array([0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)])


def yaw_from_quaternion(q: np.ndarray) -> float:
    """Heading (rotation about +z, radians in (-pi, pi]) of a quaternion (x, y, z, w), as tf2's
    ``getYaw``: the yaw of the ZYX Euler decomposition."""
    x, y, z, w = _as_quaternions(q)
    return float(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))


def slerp(q0: np.ndarray, q1: np.ndarray, t: float | np.ndarray) -> np.ndarray:
    """Spherical linear interpolation from ``q0`` (t=0) to ``q1`` (t=1) along the shorter arc.

    ``q0``, ``q1``: (4,) or (N, 4) (x, y, z, w); ``t``: scalar or (N,). Returns (4,) or (N, 4)
    unit quaternions. Nearly equal inputs fall back to normalised lerp, where SLERP's
    ``sin(theta)`` denominator would lose precision.
    """
    if np.ndim(q0) == 1 and np.ndim(q1) == 1 and np.ndim(t) == 0:
        return _slerp_one([float(v) for v in q0], [float(v) for v in q1], float(t))
    a = _as_quaternions(q0)
    b = _as_quaternions(q1)
    t = np.asarray(t, dtype=np.float64)[..., None]
    dot = np.sum(a * b, axis=-1, keepdims=True)
    # q and -q are the same rotation: flip one so the path is the short way round.
    b = np.where(dot < 0, -b, b)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin_theta = np.sin(theta)
    near = sin_theta < 1e-6
    safe = np.where(near, 1.0, sin_theta)
    wa = np.where(near, 1.0 - t, np.sin((1.0 - t) * theta) / safe)
    wb = np.where(near, t, np.sin(t * theta) / safe)
    out = wa * a + wb * b
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


def make_transform(translation: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """(4, 4) float64 from a (3,) translation in metres and a (4,) quaternion (x, y, z, w) or a
    (3, 3) rotation matrix."""
    t = np.asarray(translation, dtype=np.float64)
    if t.shape != (3,):
        raise ValueError(f"translation: expected shape (3,), got {t.shape}")
    r = np.asarray(rotation, dtype=np.float64)
    out = np.eye(4)
    out[:3, :3] = r if r.shape == (3, 3) else quaternion_to_matrix(r)
    out[:3, 3] = t
    return out


def matrix_from_transform(t: Transform) -> np.ndarray:
    """``T_parent_child`` (4, 4) float64 of a :class:`~stereoviz.types.Transform`."""
    return make_transform(t.translation, t.rotation)


def invert_transform(t: np.ndarray) -> np.ndarray:
    """Inverse of a rigid (4, 4) transform, or of a stack (N, 4, 4), using R^T rather than a
    general matrix inverse (exact for rigid motions, and cheaper)."""
    t = np.asarray(t, dtype=np.float64)
    if t.shape[-2:] != (4, 4):
        raise ValueError(f"transform: expected shape (..., 4, 4), got {t.shape}")
    out = np.zeros_like(t)
    rt = np.swapaxes(t[..., :3, :3], -1, -2)
    out[..., :3, :3] = rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", rt, t[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def compose(*transforms: np.ndarray) -> np.ndarray:
    """Product ``T1 @ T2 @ ...`` of (4, 4) (or broadcastable (N, 4, 4)) transforms, so
    ``compose(T_a_b, T_b_c)`` is ``T_a_c``."""
    if not transforms:
        return np.eye(4)
    out = np.asarray(transforms[0], dtype=np.float64)
    for t in transforms[1:]:
        out = out @ np.asarray(t, dtype=np.float64)
    return out


def transform_points(t: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a (4, 4) transform to points (N, 3) (or a single (3,)).

    Computed in float64; the result keeps the input's floating dtype (float32 clouds stay
    float32), integer input comes back as float64.
    """
    p = np.asarray(points)
    t = np.asarray(t, dtype=np.float64)
    if t.shape != (4, 4):
        raise ValueError(f"transform: expected shape (4, 4), got {t.shape}")
    if p.shape[-1:] != (3,):
        raise ValueError(f"points: expected shape (N, 3) or (3,), got {p.shape}")
    out = p.astype(np.float64) @ t[:3, :3].T + t[:3, 3]
    dtype = p.dtype if np.issubdtype(p.dtype, np.floating) else np.float64
    return out.astype(dtype, copy=False)


def transform_from_odometry(odom: Odometry) -> Transform:
    """The ``frame_id → child_frame_id`` link an ``Odometry`` message describes, for recordings
    that carry odometry but no ``/tf`` (nav2 itself gets odom → base_link from this message)."""
    return Transform(
        stamp_ns=odom.stamp_ns,
        parent=odom.frame_id,
        child=odom.child_frame_id,
        translation=np.asarray(odom.position, dtype=np.float64),
        rotation=np.asarray(odom.orientation, dtype=np.float64),
    )


# --------------------------------------------------------------------------------------------
# The buffer
# --------------------------------------------------------------------------------------------


class _DynamicLink:
    """Samples of one dynamic parent → child link, sorted by stamp, in growable arrays."""

    __slots__ = ("parent", "stamps", "trans", "quats", "n")

    def __init__(self, parent: str) -> None:
        self.parent = parent
        self.stamps = np.empty(16, dtype=np.int64)
        self.trans = np.empty((16, 3))
        self.quats = np.empty((16, 4))
        self.n = 0

    def _make_room(self, max_history_ns: int | None) -> None:
        """Called when full: drop samples older than the history window, else double."""
        n = self.n
        if max_history_ns is not None:
            cut = int(np.searchsorted(self.stamps[:n], self.stamps[n - 1] - max_history_ns))
            if cut:
                k = n - cut
                self.stamps[:k] = self.stamps[cut:n]
                self.trans[:k] = self.trans[cut:n]
                self.quats[:k] = self.quats[cut:n]
                self.n = n = k
            # Grow only when the window itself fills more than half: memory stays < 2x window.
            if n <= len(self.stamps) // 2:
                return
        cap = 2 * len(self.stamps)
        self.stamps = np.concatenate([self.stamps[:n], np.empty(cap - n, dtype=np.int64)])
        self.trans = np.concatenate([self.trans[:n], np.empty((cap - n, 3))])
        self.quats = np.concatenate([self.quats[:n], np.empty((cap - n, 4))])

    def add(
        self, stamp: int, trans: np.ndarray, quat: np.ndarray, max_history_ns: int | None
    ) -> None:
        n = self.n
        i = (
            n
            if n == 0 or stamp > self.stamps[n - 1]
            else int(np.searchsorted(self.stamps[:n], stamp))
        )
        if i < n and self.stamps[i] == stamp:  # repeated stamp: the newer message wins
            self.trans[i] = trans
            self.quats[i] = quat
            return
        if n == len(self.stamps):
            self._make_room(max_history_ns)
            self.add(stamp, trans, quat, max_history_ns)  # leaves room: recurses once at most
            return
        if i < n:  # out-of-order arrival (rare): shift the tail by one
            self.stamps[i + 1 : n + 1] = self.stamps[i:n]
            self.trans[i + 1 : n + 1] = self.trans[i:n]
            self.quats[i + 1 : n + 1] = self.quats[i:n]
        self.stamps[i] = stamp
        self.trans[i] = trans
        self.quats[i] = quat
        self.n = n + 1

    def _check(self, stamp: int, tolerance_ns: int, child: str) -> tuple[int, int]:
        lo, hi = int(self.stamps[0]), int(self.stamps[self.n - 1])
        if stamp < lo - tolerance_ns or stamp > hi + tolerance_ns:
            raise ExtrapolationError(
                f"TF link {self.parent} -> {child}: requested t={stamp} ns would extrapolate, "
                f"have [{lo}, {hi}] ns ({self.n} samples, tolerance {tolerance_ns} ns)"
            )
        return lo, hi

    def matrix_at(self, stamp: int, tolerance_ns: int, child: str) -> np.ndarray:
        """(4, 4) ``T_parent_child`` at one stamp: the scalar twin of :meth:`matrices`, about
        5x cheaper for the common one-lookup-per-frame case."""
        lo, hi = self._check(stamp, tolerance_ns, child)
        q = min(max(stamp, lo), hi)
        j = min(max(int(np.searchsorted(self.stamps[: self.n], q, side="right")), 1), self.n - 1)
        i = max(j - 1, 0)
        span = int(self.stamps[j]) - int(self.stamps[i])
        if span <= 0:
            return make_transform(self.trans[i], self.quats[i])
        alpha = (q - int(self.stamps[i])) / span
        trans = self.trans[i] + alpha * (self.trans[j] - self.trans[i])
        return make_transform(trans, slerp(self.quats[i], self.quats[j], alpha))

    def matrices(self, stamps: np.ndarray, tolerance_ns: int, child: str) -> np.ndarray:
        """(N, 4, 4) ``T_parent_child`` at ``stamps`` (N,) int64."""
        s = self.stamps[: self.n]
        lo, hi = int(s[0]), int(s[-1])
        bad = (stamps < lo - tolerance_ns) | (stamps > hi + tolerance_ns)
        if np.any(bad):
            self._check(int(stamps[np.argmax(bad)]), tolerance_ns, child)
        # Within tolerance outside the samples: hold the end sample rather than extrapolate.
        q = np.clip(stamps, lo, hi)
        j = np.clip(np.searchsorted(s, q, side="right"), 1, max(self.n - 1, 1))
        i = j - 1
        if self.n == 1:
            j = i
        span = (s[j] - s[i]).astype(np.float64)
        alpha = np.where(span > 0, (q - s[i]) / np.where(span > 0, span, 1.0), 0.0)
        trans = self.trans[i] + alpha[:, None] * (self.trans[j] - self.trans[i])
        quats = slerp(self.quats[i], self.quats[j], alpha)
        out = np.zeros((len(stamps), 4, 4))
        out[:, :3, :3] = quaternion_to_matrix(quats)
        out[:, :3, 3] = trans
        out[:, 3, 3] = 1.0
        return out


class TfBuffer:
    """All TF links of a recording, queried like tf2's ``Buffer.lookup_transform``.

    Each frame has at most one parent (TF is a forest). A link is static (``Transform.static``,
    from ``/tf_static``: one timeless matrix) or dynamic (``/tf``, odometry: time-stamped samples
    kept sorted in arrays, ~64 bytes per sample). ``max_history_ns`` bounds how far back dynamic
    samples are kept (like tf2's cache time); the default ``None`` keeps the whole recording,
    which an offline viewer that scrubs back and forth needs (30 min of a 50 Hz link is ~6 MB).
    """

    def __init__(
        self, *, max_extrapolation_ns: int = 100_000_000, max_history_ns: int | None = None
    ) -> None:
        if max_extrapolation_ns < 0:
            raise ValueError(f"max_extrapolation_ns: expected >= 0, got {max_extrapolation_ns}")
        if max_history_ns is not None and max_history_ns <= 0:
            raise ValueError(f"max_history_ns: expected > 0 or None, got {max_history_ns}")
        self.max_extrapolation_ns = int(max_extrapolation_ns)
        self.max_history_ns = max_history_ns
        self._parent: dict[str, str] = {}
        self._static: dict[str, np.ndarray] = {}
        self._dynamic: dict[str, _DynamicLink] = {}
        self._known: set[str] = set()

    # -- filling --------------------------------------------------------------------------

    def add(self, t: Transform) -> None:
        """Add one link sample. A repeated static link replaces the old value; a frame that
        changes parent, or switches between static and dynamic, is re-linked with a
        :class:`~stereoviz.errors.RecordingWarning` (tf2 does the same with a console warning).
        Raises :class:`TransformError` for a link that would close a loop, and (as tf2's
        ``setTransform`` does) for a NaN/inf value or a zero quaternion; the buffer is then
        unchanged."""
        child, parent = t.child, t.parent
        if not child or not parent or child == parent:
            raise TransformError(
                f"TF link: expected distinct non-empty parent and child frames, "
                f"got parent {parent!r}, child {child!r}"
            )
        trans = np.asarray(t.translation, dtype=np.float64).reshape(3)
        raw_quat = np.asarray(t.rotation, dtype=np.float64).reshape(4)
        norm = math.hypot(*raw_quat.tolist())  # no overflow (nor its warning) for 1e200
        # Beyond MAX_TRANSLATION_M (far past any geodetic frame) is a corrupt value, whose
        # products would overflow to inf further down.
        if not (
            np.isfinite(trans).all()
            and float(np.abs(trans).max()) <= MAX_TRANSLATION_M
            and math.isfinite(norm)
            and norm > 1e-12
        ):
            raise TransformError(
                f"TF link {parent} -> {child} at t={int(t.stamp_ns)} ns: expected a finite "
                f"translation (|x|, |y|, |z| <= {MAX_TRANSLATION_M:g} m) and a finite non-zero "
                f"quaternion, found translation {trans.tolist()}, rotation {raw_quat.tolist()} "
                "(ignored, as tf2 does)"
            )
        old_parent = self._parent.get(child)
        if old_parent != parent:
            self._check_no_loop(parent, child)
            if old_parent is not None:
                warnings.warn(
                    f"TF frame {child!r} changed parent from {old_parent!r} to {parent!r}; "
                    "earlier samples dropped",
                    RecordingWarning,
                    stacklevel=2,
                )
                self._static.pop(child, None)
                self._dynamic.pop(child, None)
            self._parent[child] = parent
            self._known = self.frames() if old_parent is not None else self._known | {parent, child}
        quat = raw_quat / norm
        if t.static:
            if child in self._dynamic:
                warnings.warn(
                    f"TF frame {child!r} was dynamic and is now static; dynamic samples dropped",
                    RecordingWarning,
                    stacklevel=2,
                )
                del self._dynamic[child]
            self._static[child] = make_transform(trans, quat)
            return
        if child in self._static:
            warnings.warn(
                f"TF frame {child!r} was static and is now dynamic; static value dropped",
                RecordingWarning,
                stacklevel=2,
            )
            del self._static[child]
        link = self._dynamic.get(child)
        if link is None:
            link = self._dynamic[child] = _DynamicLink(parent)
        link.add(int(t.stamp_ns), trans, quat, self.max_history_ns)

    def add_many(self, transforms: Iterable[Transform]) -> None:
        """Add every transform of an iterable (e.g. all of a ``TFMessage``)."""
        for t in transforms:
            self.add(t)

    def _check_no_loop(self, parent: str, child: str) -> None:
        f: str | None = parent
        while f is not None:
            if f == child:
                raise TransformError(
                    f"TF link {parent} -> {child}: would close a loop ({child} is already an "
                    f"ancestor of {parent})"
                )
            f = self._parent.get(f)

    # -- queries --------------------------------------------------------------------------

    def frames(self) -> set[str]:
        """Every frame named as a parent or a child."""
        return set(self._parent) | set(self._parent.values())

    def edges(self) -> list[tuple[str, str]]:
        """(parent, child) of every link, sorted."""
        return sorted((p, c) for c, p in self._parent.items())

    def is_static(self, child: str) -> bool:
        """True when the link into ``child`` is static."""
        return child in self._static

    def time_range(self, child: str) -> tuple[int, int] | None:
        """(first, last) sample stamp in ns of the dynamic link into ``child``; None if static."""
        link = self._dynamic.get(child)
        if link is None:
            if child not in self._static:
                raise UnknownFrameError(f"TF frame {child!r} has no parent link in the buffer")
            return None
        return int(link.stamps[0]), int(link.stamps[link.n - 1])

    def _chain(self, frame: str) -> list[str]:
        chain = [frame]
        while chain[-1] in self._parent:
            chain.append(self._parent[chain[-1]])
        return chain

    def _trees(self) -> str:
        roots: dict[str, list[str]] = {}
        for f in sorted(self.frames()):
            roots.setdefault(self._chain(f)[-1], []).append(f)
        parts = []
        for root, members in sorted(roots.items()):
            shown = ", ".join(members[:8]) + (
                f", … ({len(members)} frames)" if len(members) > 8 else ""
            )
            parts.append(f"[{root}: {shown}]")
        return " ".join(parts) if parts else "(none)"

    def _path(self, target: str, source: str) -> tuple[list[str], list[str]]:
        """Frames from source up to the common ancestor, and from target up to it."""
        for name, f in (("target", target), ("source", source)):
            if f not in self._known:
                raise UnknownFrameError(
                    f"TF {name} frame {f!r} is unknown; known trees: {self._trees()}"
                )
        up_s, up_t = self._chain(source), self._chain(target)
        common = set(up_s) & set(up_t)
        if not common:
            raise ConnectivityError(
                f"no TF path from {source} to {target}; known trees: {self._trees()}"
            )
        # The first shared frame on the source's way up is the lowest common ancestor.
        lca = next(f for f in up_s if f in common)
        return up_s[: up_s.index(lca)], up_t[: up_t.index(lca)]

    def _to_ancestor(self, frames: list[str], stamps: np.ndarray) -> np.ndarray:
        """(N, 4, 4) transform from frames[0] up to the parent of frames[-1]."""
        out = np.broadcast_to(np.eye(4), (len(stamps), 4, 4))
        for child in frames:  # child → parent, composed on the left
            static = self._static.get(child)
            link = (
                static
                if static is not None
                else self._dynamic[child].matrices(stamps, self.max_extrapolation_ns, child)
            )
            out = link @ out
        return np.array(out)

    def lookup_many(
        self, target_frame: str, source_frame: str, stamps_ns: np.ndarray
    ) -> np.ndarray:
        """(N, 4, 4) float64 transforms mapping ``source_frame`` points into ``target_frame`` at
        each stamp of ``stamps_ns`` (N,) int; vectorised over stamps."""
        stamps = np.asarray(stamps_ns, dtype=np.int64).reshape(-1)
        up_s, up_t = self._path(target_frame, source_frame)
        try:
            t_lca_source = self._to_ancestor(up_s, stamps)
            t_lca_target = self._to_ancestor(up_t, stamps)
        except ExtrapolationError as exc:
            raise ExtrapolationError(f"TF lookup {target_frame} <- {source_frame}: {exc}") from None
        return invert_transform(t_lca_target) @ t_lca_source

    def lookup(self, target_frame: str, source_frame: str, stamp_ns: int | None) -> np.ndarray:
        """(4, 4) float64 ``T_target_source`` at ``stamp_ns`` (tf2 ``lookupTransform(target,
        source, time)``): ``p_target = T @ p_source``.

        ``stamp_ns=None`` asks for the latest time every dynamic link on the path has data for
        (tf2's ``Time(0)``). Raises :class:`UnknownFrameError` for an unknown frame,
        :class:`ConnectivityError` when the frames are in different trees and
        :class:`ExtrapolationError` when a link has no data within ``max_extrapolation_ns``.
        """
        if stamp_ns is None:
            stamp_ns = self.latest_common_time(target_frame, source_frame)
        stamp = int(stamp_ns)
        up_s, up_t = self._path(target_frame, source_frame)
        tol = self.max_extrapolation_ns
        mats = []
        try:
            for chain in (up_s, up_t):
                out = np.eye(4)
                for child in chain:
                    static = self._static.get(child)
                    link = (
                        static
                        if static is not None
                        else self._dynamic[child].matrix_at(stamp, tol, child)
                    )
                    out = link @ out
                mats.append(out)
        except ExtrapolationError as exc:
            raise ExtrapolationError(f"TF lookup {target_frame} <- {source_frame}: {exc}") from None
        return invert_transform(mats[1]) @ mats[0]

    def latest_common_time(self, target_frame: str, source_frame: str) -> int:
        """Latest stamp (ns) all dynamic links between the frames cover; 0 if all are static."""
        up_s, up_t = self._path(target_frame, source_frame)
        ends = [
            int(self._dynamic[f].stamps[self._dynamic[f].n - 1])
            for f in up_s + up_t
            if f in self._dynamic
        ]
        return min(ends) if ends else 0

    def can_transform(self, target_frame: str, source_frame: str, stamp_ns: int | None) -> bool:
        """Whether :meth:`lookup` would succeed (without raising)."""
        try:
            self.lookup(target_frame, source_frame, stamp_ns)
        except TransformError:
            return False
        return True

"""Time matching: pair left/right camera frames, and find the sample nearest a stamp.

Pure Python over integer nanosecond stamps. Stereo pairing is one-to-one and mutual-nearest:
the earliest unresolved left and right frames are paired when each is the other's nearest
remaining candidate within the tolerance; a frame whose nearest partner prefers another frame
is left unpaired. :func:`pair_stereo` does it on whole stamp lists; :class:`StereoPairer` does
the same incrementally for a stream (identical results for per-side sorted stamps), holding
only the few frames whose partner is still undecided.
"""

from __future__ import annotations

import bisect
from collections import deque
from collections.abc import Sequence
from typing import Any, Generic, NamedTuple, TypeVar

#: Default stereo pairing tolerance: hardware-synced pairs share a stamp and software-synced
#: ones differ by a few ms; 15 ms stays under half the frame period of a 30 Hz camera, so a
#: frame can never be paired with its partner's neighbour.
DEFAULT_TOLERANCE_NS = 15_000_000

T = TypeVar("T")


class StereoMatch(NamedTuple):
    """Result of :func:`pair_stereo`: indices into the input sequences.

    ``pairs``: (left index, right index), in increasing left stamp; ``unpaired_left`` and
    ``unpaired_right``: indices with no partner, in increasing stamp.
    """

    pairs: list[tuple[int, int]]
    unpaired_left: list[int]
    unpaired_right: list[int]


class PairEvent(NamedTuple):
    """One decision of :class:`StereoPairer`: ``kind`` is ``"pair"`` (both set), ``"left"``
    (an unpaired left frame; ``right`` is None) or ``"right"`` (an unpaired right frame)."""

    kind: str
    left: tuple[int, Any] | None
    right: tuple[int, Any] | None


class StereoPairer(Generic[T]):
    """Streaming mutual-nearest stereo pairing.

    Push ``(stamp_ns, item)`` per side as frames arrive (each side in nondecreasing stamp
    order; a late frame is inserted where it belongs); each push returns the decisions it made
    possible, and :meth:`finish` resolves the rest. ``max_pending`` bounds the frames held per
    side when the other camera stalls: past it the oldest decision is forced.
    """

    def __init__(self, tolerance_ns: int = DEFAULT_TOLERANCE_NS, *, max_pending: int = 16):
        if tolerance_ns < 0:
            raise ValueError(f"tolerance_ns: expected >= 0, got {tolerance_ns}")
        if max_pending < 1:
            raise ValueError(f"max_pending: expected >= 1, got {max_pending}")
        self.tolerance_ns = int(tolerance_ns)
        self.max_pending = int(max_pending)
        self._left: deque[tuple[int, T]] = deque()
        self._right: deque[tuple[int, T]] = deque()

    @staticmethod
    def _insert(q: deque[tuple[int, T]], stamp: int, item: T) -> None:
        if not q or q[-1][0] <= stamp:
            q.append((stamp, item))
            return
        # Late frame: keep the queue sorted (bisect on a list copy; queues are short).
        stamps = [s for s, _ in q]
        q.insert(bisect.bisect_right(stamps, stamp), (stamp, item))

    def push_left(self, stamp_ns: int, item: T) -> list[PairEvent]:
        self._insert(self._left, int(stamp_ns), item)
        return self._resolve(final=False)

    def push_right(self, stamp_ns: int, item: T) -> list[PairEvent]:
        self._insert(self._right, int(stamp_ns), item)
        return self._resolve(final=False)

    def finish(self) -> list[PairEvent]:
        """Resolve every held frame (end of stream)."""
        return self._resolve(final=True)

    @property
    def pending(self) -> int:
        """Frames held, both sides together."""
        return len(self._left) + len(self._right)

    def _resolve(self, final: bool) -> list[PairEvent]:
        out: list[PairEvent] = []
        left, right, tol = self._left, self._right, self.tolerance_ns
        while left or right:
            forced = final or len(left) > self.max_pending or len(right) > self.max_pending
            if not left or not right:
                if not forced:
                    break  # a frame still to come on the empty side may match the head
                if left:
                    out.append(PairEvent("left", left.popleft(), None))
                else:
                    out.append(PairEvent("right", None, right.popleft()))
                continue
            (ls, _), (rs, _) = left[0], right[0]
            if rs < ls - tol:
                out.append(PairEvent("right", None, right.popleft()))
                continue
            if ls < rs - tol:
                out.append(PairEvent("left", left.popleft(), None))
                continue
            d = abs(ls - rs)
            # Could the next right frame be nearer to this left one? Only if it is known to be,
            # or is still unknown and the head right frame is earlier than the left one.
            if len(right) > 1:
                if abs(right[1][0] - ls) < d:
                    out.append(PairEvent("right", None, right.popleft()))
                    continue
            elif rs < ls and not forced:
                break
            if len(left) > 1:
                if abs(left[1][0] - rs) < d:
                    out.append(PairEvent("left", left.popleft(), None))
                    continue
            elif ls < rs and not forced:
                break
            out.append(PairEvent("pair", left.popleft(), right.popleft()))
        return out


def pair_stereo(
    left_stamps: Sequence[int],
    right_stamps: Sequence[int],
    tolerance_ns: int = DEFAULT_TOLERANCE_NS,
) -> StereoMatch:
    """Pair left and right frames by stamp: one-to-one, mutual nearest, ``|dt| <= tolerance``.

    ``left_stamps``/``right_stamps``: integer ns, any order. Returns indices into them.
    """
    pairer: StereoPairer[int] = StereoPairer(tolerance_ns, max_pending=len(left_stamps) + 1)
    order_l = sorted(range(len(left_stamps)), key=lambda i: (int(left_stamps[i]), i))
    order_r = sorted(range(len(right_stamps)), key=lambda i: (int(right_stamps[i]), i))
    for i in order_l:
        pairer._insert(pairer._left, int(left_stamps[i]), i)
    for j in order_r:
        pairer._insert(pairer._right, int(right_stamps[j]), j)
    pairs: list[tuple[int, int]] = []
    un_l: list[int] = []
    un_r: list[int] = []
    for ev in pairer.finish():
        if ev.kind == "pair":
            assert ev.left is not None and ev.right is not None
            pairs.append((ev.left[1], ev.right[1]))
        elif ev.kind == "left":
            assert ev.left is not None
            un_l.append(ev.left[1])
        else:
            assert ev.right is not None
            un_r.append(ev.right[1])
    return StereoMatch(pairs, un_l, un_r)


def nearest(stamps_sorted: Sequence[int], t: int, max_dt_ns: int) -> int | None:
    """Index of the stamp nearest ``t`` with ``|dt| <= max_dt_ns``, or None.

    ``stamps_sorted``: nondecreasing integer ns. On a tie the earlier sample wins (it was
    already available at ``t``).
    """
    if max_dt_ns < 0:
        raise ValueError(f"max_dt_ns: expected >= 0, got {max_dt_ns}")
    n = len(stamps_sorted)
    if n == 0:
        return None
    k = bisect.bisect_left(stamps_sorted, t)
    best: int | None = None
    best_d = max_dt_ns + 1
    # The earlier neighbour first, so that it wins ties.
    for i in (k - 1, k):
        if 0 <= i < n:
            d = abs(int(stamps_sorted[i]) - t)
            if d < best_d:
                best, best_d = i, d
    return best


class NearestBuffer(Generic[T]):
    """Streaming nearest-in-time association for one sensor (LiDAR scans, odometry, …).

    :meth:`push` samples as they arrive (nondecreasing stamps); :meth:`settled` says whether a
    sample arriving later could still be nearer to ``t`` than what is held (so a consumer
    knows when to stop waiting); :meth:`best` returns the nearest within ``max_dt_ns``.
    Samples older than the last :meth:`prune` bound are dropped, so memory stays flat.
    """

    def __init__(self, max_dt_ns: int, *, max_items: int = 256):
        if max_dt_ns < 0:
            raise ValueError(f"max_dt_ns: expected >= 0, got {max_dt_ns}")
        self.max_dt_ns = int(max_dt_ns)
        self.max_items = int(max_items)
        self._stamps: list[int] = []
        self._items: list[Any] = []
        self.latest: int | None = None

    def __len__(self) -> int:
        return len(self._stamps)

    def push(self, stamp_ns: int, item: T) -> None:
        s = int(stamp_ns)
        k = bisect.bisect_right(self._stamps, s)
        self._stamps.insert(k, s)
        self._items.insert(k, item)
        self.latest = s if self.latest is None else max(self.latest, s)
        if len(self._stamps) > self.max_items:
            del self._stamps[0], self._items[0]

    def best(self, t: int) -> T | None:
        i = nearest(self._stamps, int(t), self.max_dt_ns)
        return None if i is None else self._items[i]

    def settled(self, t: int) -> bool:
        """True when no later sample (stamp >= the latest seen) can beat the current best."""
        if self.latest is None:
            return False
        i = nearest(self._stamps, int(t), self.max_dt_ns)
        if i is None:
            return self.latest > t + self.max_dt_ns
        return self.latest >= t + abs(self._stamps[i] - t)

    def prune(self, t: int) -> None:
        """Forget samples that cannot match any stamp >= ``t`` (older than ``t - max_dt_ns``)."""
        k = bisect.bisect_left(self._stamps, int(t) - self.max_dt_ns)
        if k > 0:
            del self._stamps[:k], self._items[:k]

"""Rectified stereo frames from a recording: which image topics are raw, and rectifying them.

An image topic is taken as rectified by its name (``image_rect``, ``image_rect_color``,
RealSense ``image_rect_raw``, OAK-D ``left_rect/…``: a ``rect``/``rectified`` name token), or
else by its CameraInfo (no distortion, ``R = I``, ``K = P[:, :3]``:
:func:`~stereoviz.pipeline.rectify.needs_rectification`). The name wins because ``image_proc``
publishes ``image_rect`` beside the *raw* camera's ``camera_info``, whose D and R describe the
raw image: going by the CameraInfo alone would rectify those images a second time.

:class:`StereoRectifier` does it for the frames of one recording (``Recording.frames()`` uses one
per recording, so the remap tables are computed once per calibration): raw pairs are rectified
(:func:`~stereoviz.pipeline.rectify.rectify_pair`), rectified-by-name ones only get their
CameraInfo normalised, and every yielded frame's CameraInfo describes its images.
"""

from __future__ import annotations

import re
import warnings
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from stereoviz.errors import RecordingError, RecordingWarning
from stereoviz.pipeline.rectify import (
    RectifyMaps,
    check_stereo_calibration,
    describe_distortion,
    plan_rectification,
    rectify_box,
    rectify_pair,
)
from stereoviz.types import CameraInfo, StereoPair

if TYPE_CHECKING:
    from stereoviz.io.frames import SensorFrame
    from stereoviz.io.mcap_reader import Recording

__all__ = [
    "RECTIFIED_TOKENS",
    "SideRectification",
    "StereoRectifier",
    "calibration_problem",
    "rectification_report",
    "topic_is_rectified",
]

#: Name tokens that mark an image topic as rectified by its publisher.
RECTIFIED_TOKENS = frozenset({"rect", "rectified"})


def topic_is_rectified(topic: str | None) -> bool:
    """True for ``…/image_rect``, ``…/image_rect_color``, ``…/image_rect_raw`` (RealSense:
    rectified, unprocessed), ``/oak/left_rect/image_raw`` … (a ``rect`` name token)."""
    if not topic:
        return False
    return bool(RECTIFIED_TOKENS & {t for t in re.split(r"[/_\-.]+", topic.lower()) if t})


def _swap_hint(left_topic: str, right_topic: str) -> str:
    return (
        f"swap them with --topic left_image={right_topic} --topic right_image={left_topic} "
        '(or a layout\'s "topics")'
    )


@dataclass(frozen=True)
class SideRectification:
    """What happens to one camera's images. ``state``: ``"rectified"`` (used as recorded),
    ``"raw"`` (rectified by stereoviz) or ``"unknown"`` (no CameraInfo); ``reason``: why."""

    topic: str
    state: str
    reason: str

    def describe(self) -> str:
        """``"rectified (topic name)"``, ``"raw → rectified by stereoviz (plumb_bob distortion,
        R ≠ I)"`` …, as ``stereoviz info`` prints it."""
        head = "raw → rectified by stereoviz" if self.state == "raw" else self.state
        return f"{head} ({self.reason})" if self.reason else head


def rectification_report(
    left_topic: str,
    right_topic: str,
    left_info: CameraInfo | None,
    right_info: CameraInfo | None,
) -> tuple[SideRectification, SideRectification]:
    """What :class:`StereoRectifier` will do with each image topic of a pair, given each
    camera's (first) CameraInfo."""
    topics = {"left": left_topic, "right": right_topic}
    infos = {"left": left_info, "right": right_info}
    named = {s for s, t in topics.items() if topic_is_rectified(t)}
    plan = {"left": False, "right": False}
    if left_info is not None and right_info is not None:
        plan = plan_rectification(left_info, right_info, rectified_sides=named)
    out = []
    for side in ("left", "right"):
        info = infos[side]
        if side in named:
            out.append(SideRectification(topics[side], "rectified", "topic name"))
        elif info is None:
            out.append(SideRectification(topics[side], "unknown", "no CameraInfo"))
        elif plan[side]:
            why = describe_distortion(info) or "onto the left camera's rectified intrinsics"
            out.append(SideRectification(topics[side], "raw", why))
        else:
            out.append(SideRectification(topics[side], "rectified", "CameraInfo: D = 0, R = I"))
    return out[0], out[1]


def calibration_problem(
    left_topic: str,
    right_topic: str,
    left_info: CameraInfo | None,
    right_info: CameraInfo | None,
) -> str | None:
    """Why the pair's calibration cannot be used (the one-line RecordingError text of
    :func:`~stereoviz.pipeline.rectify.check_stereo_calibration`), or None when it can."""
    if left_info is None or right_info is None:
        return None
    named = {s for s, t in (("left", left_topic), ("right", right_topic)) if topic_is_rectified(t)}
    plan = plan_rectification(left_info, right_info, rectified_sides=named)
    try:
        check_stereo_calibration(
            left_info,
            right_info,
            rectified=not any(plan.values()),
            swap_hint=_swap_hint(left_topic, right_topic),
        )
    except RecordingError as exc:
        return str(exc)
    return None


class StereoRectifier:
    """Rectifies the stereo pairs of one recording (remap tables cached per calibration).

    ``left_topic`` / ``right_topic``: the image topics (their names decide which are rectified
    already); ``source``: the file, prefixed to errors.
    """

    def __init__(
        self,
        left_topic: str,
        right_topic: str,
        *,
        source: str = "",
        max_maps: int = 8,
    ) -> None:
        self.left_topic, self.right_topic = left_topic, right_topic
        self.source = source
        self.maps = RectifyMaps(max_maps)
        self._warned: set[str] = set()
        self.rectified_sides = frozenset(
            s for s, t in (("left", left_topic), ("right", right_topic)) if topic_is_rectified(t)
        )

    @classmethod
    def for_recording(cls, recording: Recording) -> StereoRectifier:
        tm = recording.topic_map
        tm.require_stereo()
        assert tm.left_image and tm.right_image
        return cls(tm.left_image, tm.right_image, source=str(recording.path))

    def _where(self) -> str:
        head = f"{self.source}: " if self.source else ""
        return f"{head}stereo pair {self.left_topic} + {self.right_topic}"

    def rectify(self, pair: StereoPair) -> StereoPair:
        """The pair as :func:`~stereoviz.pipeline.rectify.rectify_pair` makes it; errors name
        the file and topics."""
        try:
            return rectify_pair(
                pair,
                self.maps,
                rectified_sides=self.rectified_sides,
                swap_hint=_swap_hint(self.left_topic, self.right_topic),
            )
        except RecordingError as exc:
            raise RecordingError(f"{self._where()}: {exc}") from None

    def check(self, left_info: CameraInfo | None, right_info: CameraInfo | None) -> None:
        """Raise now (RecordingError) if pairs with these CameraInfos will need rectifying and
        their calibration cannot be used; nothing when they are rectified already."""
        if left_info is None or right_info is None:
            return
        plan = plan_rectification(left_info, right_info, rectified_sides=self.rectified_sides)
        if not any(plan.values()):
            return
        try:
            check_stereo_calibration(
                left_info,
                right_info,
                rectified=False,
                swap_hint=_swap_hint(self.left_topic, self.right_topic),
            )
        except RecordingError as exc:
            raise RecordingError(f"{self._where()}: {exc}") from None

    def frames(
        self,
        frames: Iterable[SensorFrame],
        first_infos: tuple[CameraInfo | None, CameraInfo | None] | None = None,
    ) -> Iterator[SensorFrame]:
        """``frames`` with every stereo pair rectified. ``first_infos`` (the recording's first
        left/right CameraInfo) are checked at the call, so a bad calibration fails before the
        first frame is read."""
        if first_infos is not None:
            self.check(*first_infos)
        return self._rectified(frames)

    def _rectified(self, frames: Iterable[SensorFrame]) -> Iterator[SensorFrame]:
        for frame in frames:
            try:
                stereo = self.rectify(frame.stereo)
            except RecordingError as exc:
                # One pair with an unusable CameraInfo (NaN, zero focal length) mid-recording:
                # drop that pair, say so once, and go on with the rest.
                text = f"{exc}; pairs with this calibration are skipped"
                if text not in self._warned:
                    self._warned.add(text)
                    warnings.warn(text, RecordingWarning, stacklevel=2)
                continue
            if stereo is frame.stereo:
                yield frame
                continue
            yield replace(frame, stereo=stereo, **self._rectified_extras(frame, stereo))

    def _rectified_extras(self, frame: SensorFrame, stereo: StereoPair) -> dict[str, Any]:
        """The simulator's true boxes of the remapped sides, moved into rectified pixels like
        their images (a box's bent outline is bounded again), and the raw left CameraInfo."""
        raw = frame.stereo
        # rectify_pair hands a side's image back unchanged unless it remapped it.
        left_remapped, right_remapped = stereo.left is not raw.left, stereo.right is not raw.right
        out: dict[str, Any] = {"raw_left_info": raw.left_info} if left_remapped else {}
        for key, boxes, info, new, remapped in (
            ("gt_left", frame.gt_left, raw.left_info, stereo.left_info, left_remapped),
            ("gt_right", frame.gt_right, raw.right_info, stereo.right_info, right_remapped),
        ):
            if boxes and remapped:
                P = np.asarray(new.P, dtype=np.float64).reshape(3, 4)
                out[key] = [replace(b, box=rectify_box(b.box, info, P)) for b in boxes]
        return out

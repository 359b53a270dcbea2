"""Fixtures for the viewer tests: a real viser server on 127.0.0.1 and frames built in code."""

from __future__ import annotations

from collections.abc import Iterator
from types import SimpleNamespace

import numpy as np
import pytest

from stereoviz.types import CameraInfo, Cylinder, Detection, ImageFrame, ObjectEstimate


@pytest.fixture()
def server() -> Iterator[object]:
    import viser

    srv = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        yield srv
    finally:
        srv.stop()


def camera_info(width: int = 640, height: int = 480, fx: float = 460.0) -> CameraInfo:
    k = np.array([[fx, 0, 319.5], [0, fx, 239.5], [0, 0, 1.0]])
    p = np.hstack([k, np.zeros((3, 1))])
    return CameraInfo(
        0, "camera_left_optical", width, height, "plumb_bob", np.zeros(5), k, np.eye(3), p
    )


def image(value: int = 120, width: int = 640, height: int = 480) -> ImageFrame:
    data = np.full((height, width, 3), value, dtype=np.uint8)
    return ImageFrame(0, "camera_left_optical", "rgb8", data)


def cylinder(
    x: float, y: float, radius: float = 0.2, height: float = 1.0, label: str = "bottle"
) -> Cylinder:
    return Cylinder(np.array([x, y, 0.0]), radius, height, "odom", label)


def estimate(depth: float, width: float, height: float, cls: str = "bottle") -> ObjectEstimate:
    return ObjectEstimate(
        cls,
        0.9,
        40.0,
        depth,
        width,
        height,
        (100.0, 100.0, 150.0, 200.0),
        (80.0, 100.0, 130.0, 200.0),
        np.array([0.0, 0.0, depth]),
    )


def detection(
    box: tuple[float, float, float, float], cls: str = "bottle", score: float = 0.87
) -> Detection:
    return Detection(0, cls, score, box)


@pytest.fixture()
def build() -> SimpleNamespace:
    """Builders of the values a frame holds: ``build.cylinder(x, y)``, ``build.image()`` …"""
    return SimpleNamespace(
        camera_info=camera_info,
        image=image,
        cylinder=cylinder,
        estimate=estimate,
        detection=detection,
    )

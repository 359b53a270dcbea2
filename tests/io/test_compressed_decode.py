"""CompressedImage decoding: colour JPEGs straight to RGB, everything else as before."""

from __future__ import annotations

from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from stereoviz.errors import RecordingError
from stereoviz.io.ros_decode import compressed_image_from_ros, jpeg_components


def _msg(data: bytes, fmt: str = "jpeg") -> SimpleNamespace:
    stamp = SimpleNamespace(sec=3, nanosec=5)
    return SimpleNamespace(
        header=SimpleNamespace(stamp=stamp, frame_id="cam"), format=fmt, data=memoryview(data)
    )


def _image(h: int = 37, w: int = 53, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    base = rng.integers(0, 256, (h // 4 + 1, w // 4 + 1, 3), dtype=np.uint8)
    return cv2.resize(base, (w, h), interpolation=cv2.INTER_LINEAR)  # JPEG-friendly texture


def _jpeg(img: np.ndarray, *params: int) -> bytes:
    ok, buf = cv2.imencode(".jpg", img, list(params))
    assert ok
    return buf.tobytes()


def _reference(data: bytes) -> np.ndarray:
    """The old path: decode unchanged (BGR), then swap to RGB."""
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB) if img.ndim == 3 else img


@pytest.mark.parametrize(
    "params",
    [
        (),
        (cv2.IMWRITE_JPEG_QUALITY, 40),
        (cv2.IMWRITE_JPEG_PROGRESSIVE, 1),
        (cv2.IMWRITE_JPEG_OPTIMIZE, 1, cv2.IMWRITE_JPEG_RST_INTERVAL, 2),
        (cv2.IMWRITE_JPEG_SAMPLING_FACTOR, cv2.IMWRITE_JPEG_SAMPLING_FACTOR_444),
    ],
)
def test_colour_jpeg_equals_bgr_decode_then_swap(params: tuple[int, ...]) -> None:
    data = _jpeg(_image(), *params)
    assert jpeg_components(data) == 3
    frame = compressed_image_from_ros(_msg(data, "bgr8; jpeg compressed bgr8"))
    assert frame.data.shape == (37, 53, 3) and frame.data.dtype == np.uint8
    assert np.array_equal(frame.data, _reference(data))
    assert frame.encoding == "jpeg" and frame.stamp_ns == 3_000_000_005


def test_grey_jpeg_stays_one_channel() -> None:
    grey = _image()[:, :, 0].copy()
    data = _jpeg(grey)
    assert jpeg_components(data) == 1
    frame = compressed_image_from_ros(_msg(data, "mono8; jpeg compressed mono8"))
    assert frame.data.shape == (37, 53)
    assert np.array_equal(frame.data, _reference(data))


def test_components_found_after_app_segments_and_fill_bytes() -> None:
    data = _jpeg(_image())
    # An EXIF-like APP1 segment and fill bytes between segments, as cameras write them.
    app1 = b"\xff\xe1" + (2 + 10).to_bytes(2, "big") + b"Exif\x00\x00" + b"\x00" * 4
    spliced = data[:2] + app1 + b"\xff\xff" + data[2:]
    assert jpeg_components(spliced) == 3
    assert np.array_equal(compressed_image_from_ros(_msg(spliced)).data, _reference(data))


@pytest.mark.parametrize(
    "data",
    [
        b"",
        b"\xff\xd8",
        b"\x89PNG\r\n\x1a\n....",
        b"\xff\xd8\xff\xda\x00\x02",
        b"\xff\xd8\x00\x00\x00",
    ],
)
def test_components_of_non_jpeg_or_truncated_is_none(data: bytes) -> None:
    assert jpeg_components(data) is None


def test_png_colour_still_rgb() -> None:
    img = _image()
    ok, buf = cv2.imencode(".png", img)
    assert ok
    frame = compressed_image_from_ros(_msg(buf.tobytes(), "png"))
    assert np.array_equal(frame.data, cv2.cvtColor(img, cv2.COLOR_BGR2RGB))


def test_undecodable_colour_jpeg_is_one_error() -> None:
    from stereoviz.io.ros_decode import convert

    data = _jpeg(_image())
    sof = data.index(b"\xff\xc0")
    broken = data[: sof + 10]  # a colour SOF header, then nothing a decoder can use
    assert jpeg_components(broken) == 3
    with pytest.raises(RecordingError, match=r"/cam/compressed.*data"):
        convert("sensor_msgs/msg/CompressedImage", _msg(broken), topic="/cam/compressed",
                log_time_ns=7)  # fmt: skip

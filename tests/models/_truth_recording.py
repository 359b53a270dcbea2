"""A tiny recording with ground truth, written with the project's own writer: 160 x 120 px,
fx = 100 px, B = 0.2 m (analytic Z = 20 / D), the robot standing at odom x = 1. Objects:

- 1 ``bottle`` (cylinder 0.08 x 0.3 m) 4 m ahead: boxes (70, 40, 74, 70) / (65, 40, 69, 70),
  D = 5 px;
- 2 ``book`` (box 0.2 x 0.04 x 0.25 m) 2 m ahead, 1 m right: D = 10 px, occlusion 0.1 left /
  0.5 right;
- 3 ``jug`` in the left image only, cut by its left border;
- with ``with_cut_object``: 4 ``box`` (0.04 x 0.6 x 0.4 m) 2 m ahead, cut by the right border
  in both images: boxes (120, 50, 160, 70) / (110, 50, 160, 70), its left column 10 px apart
  (Z = 2 m; Eq. 1 over both columns gives 5 px, 4 m).

Test modules import it after putting this folder on ``sys.path`` (the test folders are not
packages).
"""

from __future__ import annotations

import numpy as np

from stereoviz.io import ros_encode as enc
from stereoviz.io.mcap_writer import RecordingWriter
from stereoviz.pipeline.stereo import StereoRig
from stereoviz.pipeline.transforms import matrix_to_quaternion, quaternion_from_yaw
from stereoviz.types import BoxAnnotation, CameraInfo, GroundTruthObject, ImageFrame, Transform

RIG = StereoRig(fx=100.0, fy=100.0, cx=79.5, cy=59.5, baseline_m=0.2, width=160, height=120)
R_BODY_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
T0 = 1_700_000_000_000_000_000
UNIT_Q = np.array([0.0, 0.0, 0.0, 1.0])


def _box(oid, cls, box, occ=0.0):
    return BoxAnnotation(oid, cls, tuple(float(v) for v in box), occ)


def write_truth_recording(
    path, n_frames: int = 2, with_truth: bool = True, with_cut_object: bool = False
):
    """A 160 x 120 recording (fx 100, B 0.2) with the robot at odom x = 1 and two objects:
    a bottle 4 m ahead (boxes 5 px apart) and a book 2 m ahead, 1 m right (10 px apart)."""
    lt = CameraInfo(0, "camera_left_optical", 160, 120, "plumb_bob", np.zeros(5),
                    np.array([[100, 0, 79.5], [0, 100, 59.5], [0, 0, 1.0]]), np.eye(3),
                    np.array([[100, 0, 79.5, 0], [0, 100, 59.5, 0], [0, 0, 1.0, 0]]))  # fmt: skip
    rp = lt.P.copy()
    rp[0, 3] = -20.0
    rt = CameraInfo(0, "camera_right_optical", 160, 120, "plumb_bob", np.zeros(5), lt.K, np.eye(3),
                    rp)  # fmt: skip
    q_opt = matrix_to_quaternion(R_BODY_OPTICAL)
    static = [
        Transform(T0, "base_link", "camera_left", np.array([0.1, 0.1, 0.5]), UNIT_Q, True),
        Transform(T0, "camera_left", "camera_left_optical", np.zeros(3), q_opt, True),
    ]  # fmt: skip
    objects = [
        GroundTruthObject(1, "bottle", "odom", np.array([5.1, 0.1, 0.5]), quaternion_from_yaw(0),
                          np.array([0.08, 0.08, 0.3]), "cylinder"),
        GroundTruthObject(2, "book", "odom", np.array([3.1, -0.9, 0.6]), quaternion_from_yaw(0),
                          np.array([0.2, 0.04, 0.25]), "box"),
    ]  # fmt: skip
    left_boxes = [_box(1, "bottle", (70, 40, 74, 70)), _box(2, "book", (120, 45, 126, 60), 0.1),
                  _box(3, "jug", (0, 50, 10, 60))]  # fmt: skip
    right_boxes = [_box(1, "bottle", (65, 40, 69, 70)), _box(2, "book", (110, 45, 116, 60), 0.5)]
    if with_cut_object:
        # Left edge at u = 120, 2 m away: x = 0.81 m in the optical frame; centre 0.3 m further.
        objects.append(GroundTruthObject(4, "box", "odom", np.array([3.1, 0.1 - 1.11, 0.49]),
                                         quaternion_from_yaw(0), np.array([0.04, 0.6, 0.4]),
                                         "box"))  # fmt: skip
        left_boxes.append(_box(4, "box", (120, 50, 160, 70)))
        right_boxes.append(_box(4, "box", (110, 50, 160, 70)))
    img = np.zeros((120, 160, 3), dtype=np.uint8)
    with RecordingWriter(path) as w:
        w.write("/tf_static", enc.TF_MESSAGE, enc.encode_tf(static), T0)
        if with_truth:
            w.write("/ground_truth/objects", enc.MARKER_ARRAY,
                    enc.encode_ground_truth_markers(objects, T0), T0)  # fmt: skip
        for k in range(n_frames):
            t = T0 + k * 100_000_000
            odom = Transform(
                t, "odom", "base_link", np.array([1.0, 0, 0]), np.array([0, 0, 0, 1.0])
            )
            w.write("/tf", enc.TF_MESSAGE, enc.encode_tf([odom]), t)
            for side, info, boxes in (("left", lt, left_boxes), ("right", rt, right_boxes)):
                frame = f"camera_{side}_optical"
                w.write_value(f"/stereo/{side}/image_raw", ImageFrame(t, frame, "rgb8", img), t)
                stamped = CameraInfo(
                    t, frame, 160, 120, "plumb_bob", info.D, info.K, info.R, info.P
                )
                w.write_value(f"/stereo/{side}/camera_info", stamped, t)
                if with_truth:
                    w.write(f"/ground_truth/{side}/boxes", enc.DETECTION2D_ARRAY,
                            enc.encode_box_annotations(boxes, t, frame), t)  # fmt: skip
    return path

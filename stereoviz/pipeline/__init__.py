"""Pure computation: numpy (and scipy/cv2) in, arrays and dataclasses out.

No files, no network, and no onnxruntime, xgboost, open3d, viser or mcap imports here.
"""

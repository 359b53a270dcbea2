"""The robot simulator: Open3D ray casting of worlds described as data.

``worlds`` (schema, loader, shipped worlds) → ``scene`` (meshes from ``catalog``/``meshes``,
appearance from ``materials``/``textures``, Open3D casting scenes) → ``render`` (shaded views,
object ids, volumes) and ``lidar`` (2-D scans, 3-D clouds), driven along a path by ``robot`` on
the sensor ``rig`` (``lens``: raw, distorted cameras and their calibration); ``groundtruth`` turns
renders into true boxes, ``imaging`` into camera JPEGs.
``simulate`` writes a ROS 2 MCAP recording; ``datasets`` (with ``procedural`` worlds) writes
detector and calibration training data. Nothing here is imported by ``stereoviz.pipeline``.
"""

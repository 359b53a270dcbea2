"""stereoviz: stereo-vision obstacles beside LiDAR, from ROS 2 MCAP recordings to nav2 costmaps."""

from __future__ import annotations

__version__ = "0.1.0"

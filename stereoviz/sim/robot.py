"""A differential-drive base following a waypoint path.

A simple controller (turn in place while the heading error is large, otherwise drive with a
proportional heading correction, i.e. smooth arcs) commands ``(v, ω)`` under speed and
acceleration limits; unicycle kinematics integrate it at 100 Hz. The result is precomputed for
the whole duration and sampled by linear interpolation, so every sensor sees the same motion.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stereoviz.sim.worlds import PathSpec

DT = 0.01  # integration step, s


@dataclass(frozen=True)
class RobotState:
    """Pose of base_link in the world: ``x``, ``y`` metres, ``yaw`` rad; twist in base_link:
    ``v`` m/s forward, ``omega`` rad/s about z."""

    x: float
    y: float
    yaw: float
    v: float
    omega: float

    def matrix(self) -> np.ndarray:
        """(4, 4) float64 pose of base_link in the world (base_link is on the floor)."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        m = np.eye(4)
        m[:2, :2] = [[c, -s], [s, c]]
        m[0, 3], m[1, 3] = self.x, self.y
        return m


def _wrap(a: float) -> float:
    return float((a + np.pi) % (2.0 * np.pi) - np.pi)


class Trajectory:
    """The robot's motion over ``[0, duration_s]`` along ``path``.

    ``accel``: m/s² limit on v; ``alpha``: rad/s² limit on ω; ``reach_m``: distance at which a
    waypoint counts as reached.
    """

    def __init__(
        self,
        path: PathSpec,
        duration_s: float,
        *,
        accel: float = 0.5,
        alpha: float = 1.5,
        reach_m: float = 0.12,
    ):
        self.path = path
        self.duration_s = float(duration_s)
        n = int(np.ceil(self.duration_s / DT)) + 2
        states = np.zeros((n, 5))  # x, y, yaw, v, omega
        pts = [np.asarray(p, dtype=np.float64) for p in path.waypoints]
        x, y = pts[0]
        yaw = float(np.arctan2(*(pts[1] - pts[0])[::-1]))
        v = w = 0.0
        order = list(range(len(pts)))
        target = 1
        stopped = False
        for k in range(n):
            states[k] = (x, y, yaw, v, w)
            if stopped:
                v_cmd = w_cmd = 0.0
            else:
                goal = pts[order[target]]
                dx, dy = goal - (x, y)
                dist = float(np.hypot(dx, dy))
                if dist < reach_m:
                    target += 1
                    if target >= len(order):
                        if path.at_end == "stop":
                            stopped = True
                        elif path.at_end == "loop":
                            order = order + list(range(len(pts)))
                        else:  # reverse: drive the path back, without repeating the end point
                            order = order + order[::-1][1:]
                    if not stopped:
                        goal = pts[order[target]]
                        dx, dy = goal - (x, y)
                        dist = float(np.hypot(dx, dy))
                if stopped:
                    v_cmd = w_cmd = 0.0
                else:
                    err = _wrap(float(np.arctan2(dy, dx)) - yaw)
                    w_cmd = float(np.clip(2.5 * err, -path.turn_rate, path.turn_rate))
                    if abs(err) > 0.35:
                        v_cmd = 0.0  # turn in place first
                    else:
                        # brake into the waypoint down to the speed its corner allows
                        v_corner = self._corner_speed(pts, order, target, path.speed)
                        room = max(dist - reach_m, 0.0)
                        v_cmd = min(path.speed, float(np.sqrt(v_corner**2 + 2 * accel * room)))
                        v_cmd *= float(np.cos(err))
            v += float(np.clip(v_cmd - v, -accel * DT, accel * DT))
            w += float(np.clip(w_cmd - w, -alpha * DT, alpha * DT))
            # unicycle integration with the mid-step heading (exact for constant v, ω to O(dt²))
            mid = yaw + 0.5 * w * DT
            x += v * np.cos(mid) * DT
            y += v * np.sin(mid) * DT
            yaw = _wrap(yaw + w * DT)
        self._t = np.arange(n) * DT
        self._s = states
        self._yaw_unwrapped = np.unwrap(states[:, 2])

    @staticmethod
    def _corner_speed(pts, order: list[int], target: int, speed: float) -> float:
        """Speed at waypoint ``order[target]``: full on a straight, 0 at a right angle or more
        (and at the end of the path, where the robot stops or turns back)."""
        if target + 1 >= len(order) or target == 0:
            return 0.0
        a = pts[order[target]] - pts[order[target - 1]]
        b = pts[order[target + 1]] - pts[order[target]]
        cos_turn = float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))
        return speed * max(0.0, cos_turn)

    def state(self, t_s: float) -> RobotState:
        """The interpolated state at ``t_s`` seconds (clamped to the simulated span)."""
        t = float(np.clip(t_s, 0.0, self._t[-1]))
        i = min(int(t / DT), len(self._t) - 2)
        f = (t - self._t[i]) / DT
        a, b = self._s[i], self._s[i + 1]
        yaw = self._yaw_unwrapped[i] * (1 - f) + self._yaw_unwrapped[i + 1] * f
        return RobotState(
            x=float(a[0] * (1 - f) + b[0] * f),
            y=float(a[1] * (1 - f) + b[1] * f),
            yaw=_wrap(float(yaw)),
            v=float(a[3] * (1 - f) + b[3] * f),
            omega=float(a[4] * (1 - f) + b[4] * f),
        )

    @property
    def distance_m(self) -> float:
        """Path length driven over the whole duration."""
        d = np.diff(self._s[:, :2], axis=0)
        return float(np.hypot(d[:, 0], d[:, 1]).sum())

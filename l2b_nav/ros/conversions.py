"""Message conversions: pedestrians <-> sensor_msgs/PointCloud2, robot state <-> Odometry, stamps.

``/humans`` carries one point per pedestrian with FLOAT32 fields x, y, z, vx, vy, radius and a UINT32
id (what crowd_sim publishes). A detector's cloud may carry only x, y (and optionally id, radius):
:func:`cloud_to_detections` reads both. A detector may also publish ``geometry_msgs/PoseArray`` (DR-SPAAM does):
:func:`poses_to_detections` reads its positions (orientations and z are ignored). Decoding validates the
layout (fields, datatypes, offsets, point_step, row_step, data size) and the values (finite, radius > 0,
unique ids) and raises :class:`ObservationError` with a one-line reason otherwise.

``/odom`` follows REP 105: the pose in ``header.frame_id``, the twist in the robot's body frame
(``child_frame_id``); :func:`odom_to_robot` returns the world-frame velocity and the yaw.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose, PoseArray, PoseStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import PointCloud2, PointField
from std_msgs.msg import Header

#: (name, datatype) of the /humans layout, in order; every field has count 1.
HUMAN_FIELDS = (("x", PointField.FLOAT32), ("y", PointField.FLOAT32), ("z", PointField.FLOAT32),
                ("vx", PointField.FLOAT32), ("vy", PointField.FLOAT32), ("radius", PointField.FLOAT32),
                ("id", PointField.UINT32))
REQUIRED_FIELDS = ("x", "y", "vx", "vy", "radius")
FLOAT_FIELDS = ("x", "y", "vx", "vy", "radius")  # read when present; x and y are always required
ID_TYPES = (PointField.UINT32, PointField.INT32)
POINT_STEP = 4 * len(HUMAN_FIELDS)
_SIZES = {PointField.INT8: 1, PointField.UINT8: 1, PointField.INT16: 2, PointField.UINT16: 2,
          PointField.INT32: 4, PointField.UINT32: 4, PointField.FLOAT32: 4, PointField.FLOAT64: 8}
_TYPE_NAMES = {PointField.INT8: "INT8", PointField.UINT8: "UINT8", PointField.INT16: "INT16",
               PointField.UINT16: "UINT16", PointField.INT32: "INT32", PointField.UINT32: "UINT32",
               PointField.FLOAT32: "FLOAT32", PointField.FLOAT64: "FLOAT64"}
_DTYPE = np.dtype({"names": [n for n, _ in HUMAN_FIELDS],
                   "formats": ["<f4"] * 6 + ["<u4"],
                   "offsets": [4 * i for i in range(len(HUMAN_FIELDS))], "itemsize": POINT_STEP})


class ObservationError(ValueError):
    """An observation message that cannot be used (one-line reason)."""


# -- time ----------------------------------------------------------------------------------------
def to_time(nanoseconds: int) -> Time:
    return Time(sec=int(nanoseconds // 1_000_000_000), nanosec=int(nanoseconds % 1_000_000_000))


def to_ns(stamp: Time) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


# -- humans ----------------------------------------------------------------------------------------
def humans_to_cloud(humans: np.ndarray, header: Header, ids: np.ndarray | None = None) -> PointCloud2:
    """(N, 5) array px, py, vx, vy, radius -> PointCloud2 (z = 0, id = row index unless given)."""
    humans = np.asarray(humans, dtype=float).reshape(-1, 5)
    n = humans.shape[0]
    rec = np.zeros(n, dtype=_DTYPE)
    rec["x"], rec["y"] = humans[:, 0], humans[:, 1]
    rec["vx"], rec["vy"], rec["radius"] = humans[:, 2], humans[:, 3], humans[:, 4]
    rec["id"] = np.arange(n) if ids is None else ids
    msg = PointCloud2(header=header, height=1, width=n, is_bigendian=False, point_step=POINT_STEP,
                      row_step=POINT_STEP * n, is_dense=True)
    msg.fields = [PointField(name=name, offset=4 * i, datatype=dt, count=1)
                  for i, (name, dt) in enumerate(HUMAN_FIELDS)]
    msg.data = rec.tobytes()
    return msg


def detections_to_cloud(xy: np.ndarray, header: Header, vel: np.ndarray | None = None,
                        radius: np.ndarray | None = None, ids: np.ndarray | None = None) -> PointCloud2:
    """A detector-style cloud: FLOAT32 x, y (+ vx, vy, radius when given) and UINT32 id (when given)."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    n = len(xy)
    cols = [("x", xy[:, 0]), ("y", xy[:, 1])]
    if vel is not None:
        vel = np.asarray(vel, dtype=float).reshape(-1, 2)
        cols += [("vx", vel[:, 0]), ("vy", vel[:, 1])]
    if radius is not None:
        cols.append(("radius", np.broadcast_to(np.asarray(radius, dtype=float), (n,))))
    names = [c for c, _ in cols] + (["id"] if ids is not None else [])
    dtype = np.dtype({"names": names, "formats": ["<f4"] * len(cols) + (["<u4"] if ids is not None else []),
                      "offsets": [4 * i for i in range(len(names))], "itemsize": 4 * len(names)})
    rec = np.zeros(n, dtype=dtype)
    for name, values in cols:
        rec[name] = values
    if ids is not None:
        rec["id"] = ids
    msg = PointCloud2(header=header, height=1, width=n, is_bigendian=False, point_step=4 * len(names),
                      row_step=4 * len(names) * n, is_dense=True)
    msg.fields = [PointField(name=name, offset=4 * i, datatype=PointField.UINT32 if name == "id" else
                             PointField.FLOAT32, count=1) for i, name in enumerate(names)]
    msg.data = rec.tobytes()
    return msg


@dataclass
class Detections:
    """One /humans cloud: positions (N, 2); velocities (N, 2), radii (N,), ids (N,) or None if absent."""

    xy: np.ndarray
    vel: np.ndarray | None
    radius: np.ndarray | None
    ids: np.ndarray | None

    def humans(self, default_radius: float = 0.3) -> np.ndarray:
        """(N, 5) px, py, vx, vy, radius (velocities must be known: ``vel`` not None)."""
        r = np.full(len(self.xy), float(default_radius)) if self.radius is None else self.radius
        return np.column_stack([self.xy, self.vel, r]) if len(self.xy) else np.zeros((0, 5))


def cloud_to_detections(msg: PointCloud2) -> Detections:
    """PointCloud2 -> :class:`Detections`; :class:`ObservationError` (one line) if malformed.

    x and y are required; vx and vy come together or not at all; radius and id are optional."""
    fields = {}
    for f in msg.fields:
        if f.name in fields:
            raise ObservationError(f"/humans: field {f.name!r} appears twice")
        fields[f.name] = f
    missing = [name for name in ("x", "y") if name not in fields]
    if missing:
        raise ObservationError(f"/humans: missing field(s) {missing}; expected FLOAT32 fields x, y "
                               "(+ vx, vy, radius FLOAT32 and id UINT32 when known)")
    if ("vx" in fields) != ("vy" in fields):
        have, lack = ("vx", "vy") if "vx" in fields else ("vy", "vx")
        raise ObservationError(f"/humans: field {have!r} without {lack!r}; give both velocities or neither")
    point_step = int(msg.point_step)
    if point_step <= 0:
        raise ObservationError(f"/humans: point_step={point_step} is invalid")
    names = [name for name in FLOAT_FIELDS if name in fields]
    formats, offsets = [], []
    endian = ">" if msg.is_bigendian else "<"
    for name in names:
        f = fields[name]
        if f.datatype != PointField.FLOAT32 or f.count != 1:
            got = _TYPE_NAMES.get(f.datatype, f"datatype {f.datatype}")
            raise ObservationError(f"/humans: field {name!r} is {got} x{f.count}; expected FLOAT32 x1")
        formats.append(endian + "f4")
        offsets.append(int(f.offset))
    if "id" in fields:
        f = fields["id"]
        if f.datatype not in ID_TYPES or f.count != 1:
            got = _TYPE_NAMES.get(f.datatype, f"datatype {f.datatype}")
            raise ObservationError(f"/humans: field 'id' is {got}; expected UINT32")
        names.append("id")
        formats.append(endian + ("u4" if f.datatype == PointField.UINT32 else "i4"))
        offsets.append(int(f.offset))
    for name, off in zip(names, offsets):
        if off < 0 or off + 4 > point_step:
            raise ObservationError(f"/humans: field {name!r} at offset {off} does not fit in "
                                   f"point_step={point_step}")
    spans = sorted(zip(offsets, names))
    for (o1, n1), (o2, n2) in zip(spans, spans[1:]):
        if o2 < o1 + 4:
            raise ObservationError(f"/humans: fields {n1!r} and {n2!r} overlap")
    width, height = int(msg.width), int(msg.height)
    row_step = int(msg.row_step)
    if height > 1 and row_step < point_step * width:
        raise ObservationError(f"/humans: row_step={row_step} < point_step*width={point_step * width}")
    if height <= 1:
        row_step = point_step * width
        if int(msg.row_step) != row_step:
            raise ObservationError(f"/humans: row_step={msg.row_step} != point_step*width={row_step}")
    data = bytes(msg.data)
    expected = row_step * height
    if len(data) != expected:
        raise ObservationError(f"/humans: {len(data)} data bytes, expected row_step*height={expected} "
                               f"(point_step={point_step}, width={width}, height={height})")
    n = width * height
    if n == 0:
        return Detections(np.zeros((0, 2)), np.zeros((0, 2)) if "vx" in fields else None,
                          np.zeros(0) if "radius" in fields else None, np.zeros(0, dtype=np.int64)
                          if "id" in fields else None)
    dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": point_step})
    rec = np.concatenate([np.frombuffer(data, dtype=dtype, count=width, offset=r * row_step)
                          for r in range(max(height, 1))])
    floats = np.stack([rec[name] for name in names if name != "id"], axis=1).astype(float)
    if not np.isfinite(floats).all():
        bad = int((~np.isfinite(floats).all(axis=1)).sum())
        raise ObservationError(f"/humans: {bad} point(s) with NaN or infinite values")
    xy = np.column_stack([rec["x"], rec["y"]]).astype(float)
    vel = np.column_stack([rec["vx"], rec["vy"]]).astype(float) if "vx" in fields else None
    radius = rec["radius"].astype(float) if "radius" in fields else None
    if radius is not None and (radius <= 0).any():
        raise ObservationError("/humans: radius must be > 0")
    ids = rec["id"].astype(np.int64) if "id" in fields else None
    if ids is not None and len(np.unique(ids)) != len(ids):
        vals, counts = np.unique(ids, return_counts=True)
        raise ObservationError(f"/humans: id {int(vals[counts > 1][0])} appears more than once")
    return Detections(xy, vel, radius, ids)


def poses_to_detections(msg: PoseArray) -> Detections:
    """PoseArray -> :class:`Detections` of positions only; :class:`ObservationError` (one line) on NaN or inf."""
    xy = np.array([(p.position.x, p.position.y) for p in msg.poses], dtype=float).reshape(-1, 2)
    bad = int((~np.isfinite(xy).all(axis=1)).sum())
    if bad:
        raise ObservationError(f"/humans: {bad} of {len(xy)} pose(s) with NaN or infinite positions")
    return Detections(xy, None, None, None)


def detections_to_poses(xy: np.ndarray, header: Header) -> PoseArray:
    """Positions (N, 2) -> PoseArray (z 0, identity orientation), as a people detector publishes them."""
    msg = PoseArray(header=header)
    for x, y in np.asarray(xy, dtype=float).reshape(-1, 2):
        p = Pose()
        p.position.x, p.position.y = float(x), float(y)
        p.orientation.w = 1.0
        msg.poses.append(p)
    return msg


def cloud_to_humans(msg: PointCloud2) -> np.ndarray:
    """PointCloud2 with x, y, vx, vy, radius -> (N, 5) float64 array; :class:`ObservationError` otherwise."""
    det = cloud_to_detections(msg)
    missing = [name for name, got in (("vx", det.vel), ("vy", det.vel), ("radius", det.radius)) if got is None]
    if missing:
        raise ObservationError(f"/humans: missing field(s) {missing}; expected FLOAT32 fields "
                               f"{list(REQUIRED_FIELDS)} (+ z FLOAT32, id UINT32)")
    return det.humans()


# -- robot -----------------------------------------------------------------------------------------
def yaw_to_quaternion(yaw: float) -> tuple[float, float]:
    """(z, w) of the rotation by ``yaw`` about the z axis."""
    return math.sin(yaw / 2.0), math.cos(yaw / 2.0)


def rotate(vx: float, vy: float, angle: float) -> tuple[float, float]:
    """The vector (vx, vy) rotated by ``angle`` (world -> body: ``-yaw``; body -> world: ``yaw``)."""
    if angle == 0.0:
        return float(vx), float(vy)
    c, s = math.cos(angle), math.sin(angle)
    return c * vx - s * vy, s * vx + c * vy


def robot_to_odom(pos, vel, header: Header, yaw: float = 0.0, child_frame_id: str = "base_link",
                  omega: float = 0.0) -> Odometry:
    """The robot (REP 105): pose (x, y, yaw) in ``header.frame_id``, twist in the body frame.

    ``vel`` is the world-frame velocity; the twist carries it rotated by ``-yaw``, and ``omega`` (a unicycle's
    turn rate) as angular.z."""
    msg = Odometry(header=header, child_frame_id=child_frame_id)
    msg.pose.pose.position.x, msg.pose.pose.position.y = float(pos[0]), float(pos[1])
    msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = yaw_to_quaternion(yaw)
    msg.twist.twist.linear.x, msg.twist.twist.linear.y = rotate(float(vel[0]), float(vel[1]), -yaw)
    msg.twist.twist.angular.z = float(omega)
    return msg


def odom_to_robot(msg: Odometry) -> tuple[np.ndarray, np.ndarray, float]:
    """Odometry -> (position (2,), world-frame velocity (2,), yaw); :class:`ObservationError` if unusable.

    REP 105: the twist is in the body frame (``child_frame_id``), so it is rotated by the yaw of the pose."""
    p, q, v = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist.linear
    vals = [p.x, p.y, q.x, q.y, q.z, q.w, v.x, v.y]
    if not all(math.isfinite(x) for x in vals):
        raise ObservationError("/odom: NaN or infinite pose or twist")
    if q.x == q.y == q.z == q.w == 0.0:
        yaw = 0.0  # an unset orientation (all zeros): read as the identity
    else:
        yaw = math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
    vx, vy = rotate(v.x, v.y, yaw)
    return np.array([p.x, p.y]), np.array([vx, vy]), yaw


def goal_to_pose(goal, header: Header) -> PoseStamped:
    msg = PoseStamped(header=header)
    msg.pose.position.x, msg.pose.position.y = float(goal[0]), float(goal[1])
    msg.pose.orientation.w = 1.0
    return msg


def pose_to_goal(msg: PoseStamped) -> np.ndarray:
    p = msg.pose.position
    if not (math.isfinite(p.x) and math.isfinite(p.y)):
        raise ObservationError("/goal: NaN or infinite position")
    return np.array([p.x, p.y])

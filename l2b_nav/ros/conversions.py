"""Message conversions: pedestrians <-> sensor_msgs/PointCloud2, robot state <-> Odometry, stamps.

``/humans`` carries one point per pedestrian with FLOAT32 fields x, y, z, vx, vy, radius and a UINT32
id. Decoding validates the layout (fields, datatypes, offsets, point_step, row_step, data size) and the
values (finite, radius > 0) and raises :class:`ObservationError` with a one-line reason otherwise.
"""
from __future__ import annotations

import math

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import PointCloud2, PointField
from std_msgs.msg import Header

#: (name, datatype) of the /humans layout, in order; every field has count 1.
HUMAN_FIELDS = (("x", PointField.FLOAT32), ("y", PointField.FLOAT32), ("z", PointField.FLOAT32),
                ("vx", PointField.FLOAT32), ("vy", PointField.FLOAT32), ("radius", PointField.FLOAT32),
                ("id", PointField.UINT32))
REQUIRED_FIELDS = ("x", "y", "vx", "vy", "radius")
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


def cloud_to_humans(msg: PointCloud2) -> np.ndarray:
    """PointCloud2 -> (N, 5) float64 array px, py, vx, vy, radius; :class:`ObservationError` if malformed."""
    fields = {}
    for f in msg.fields:
        if f.name in fields:
            raise ObservationError(f"/humans: field {f.name!r} appears twice")
        fields[f.name] = f
    missing = [name for name in REQUIRED_FIELDS if name not in fields]
    if missing:
        raise ObservationError(f"/humans: missing field(s) {missing}; expected FLOAT32 fields "
                               f"{list(REQUIRED_FIELDS)} (+ z FLOAT32, id UINT32)")
    point_step = int(msg.point_step)
    n = int(msg.width) * int(msg.height)
    if point_step <= 0:
        raise ObservationError(f"/humans: point_step={point_step} is invalid")
    names = [name for name in REQUIRED_FIELDS]
    formats = []
    offsets = []
    endian = ">" if msg.is_bigendian else "<"
    for name in names:
        f = fields[name]
        if f.datatype != PointField.FLOAT32 or f.count != 1:
            got = _TYPE_NAMES.get(f.datatype, f"datatype {f.datatype}")
            raise ObservationError(f"/humans: field {name!r} is {got} x{f.count}; expected FLOAT32 x1")
        if f.offset + 4 > point_step:
            raise ObservationError(f"/humans: field {name!r} at offset {f.offset} does not fit in "
                                   f"point_step={point_step}")
        formats.append(endian + "f4")
        offsets.append(int(f.offset))
    spans = sorted(zip(offsets, names))
    for (o1, n1), (o2, n2) in zip(spans, spans[1:]):
        if o2 < o1 + 4:
            raise ObservationError(f"/humans: fields {n1!r} and {n2!r} overlap")
    if "id" in fields and fields["id"].datatype != PointField.UINT32:
        got = _TYPE_NAMES.get(fields["id"].datatype, f"datatype {fields['id'].datatype}")
        raise ObservationError(f"/humans: field 'id' is {got}; expected UINT32")
    row_step = int(msg.row_step)
    if msg.height > 1 and row_step < point_step * msg.width:
        raise ObservationError(f"/humans: row_step={row_step} < point_step*width={point_step * msg.width}")
    if msg.height <= 1:
        row_step = point_step * int(msg.width)
        if int(msg.row_step) != row_step:
            raise ObservationError(f"/humans: row_step={msg.row_step} != point_step*width={row_step}")
    data = bytes(msg.data)
    expected = row_step * int(msg.height)
    if len(data) != expected:
        raise ObservationError(f"/humans: {len(data)} data bytes, expected row_step*height={expected} "
                               f"(point_step={point_step}, width={msg.width}, height={msg.height})")
    if n == 0:
        return np.zeros((0, 5))
    dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": point_step})
    rows = []
    for r in range(int(msg.height)):
        rows.append(np.frombuffer(data, dtype=dtype, count=int(msg.width), offset=r * row_step))
    rec = np.concatenate(rows)
    out = np.stack([rec["x"], rec["y"], rec["vx"], rec["vy"], rec["radius"]], axis=1).astype(float)
    if not np.isfinite(out).all():
        bad = int((~np.isfinite(out).all(axis=1)).sum())
        raise ObservationError(f"/humans: {bad} point(s) with NaN or infinite values")
    if (out[:, 4] <= 0).any():
        raise ObservationError("/humans: radius must be > 0")
    return out


# -- robot -----------------------------------------------------------------------------------------
def robot_to_odom(pos, vel, header: Header, child_frame_id: str = "base_link") -> Odometry:
    """Holonomic robot, yaw fixed at 0: pose (x, y) and map-frame linear velocity (vx, vy)."""
    msg = Odometry(header=header, child_frame_id=child_frame_id)
    msg.pose.pose.position.x, msg.pose.pose.position.y = float(pos[0]), float(pos[1])
    msg.pose.pose.orientation.w = 1.0
    msg.twist.twist.linear.x, msg.twist.twist.linear.y = float(vel[0]), float(vel[1])
    return msg


def odom_to_robot(msg: Odometry) -> tuple[np.ndarray, np.ndarray]:
    """Odometry -> (position (2,), velocity (2,)); :class:`ObservationError` if not finite.

    The robot is holonomic with yaw fixed, so the twist is read as map-frame velocity (as crowd_sim
    publishes it); a non-identity orientation rotates a body-frame twist into the map frame.
    """
    p, q, v = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist.linear
    vals = [p.x, p.y, q.x, q.y, q.z, q.w, v.x, v.y]
    if not all(math.isfinite(x) for x in vals):
        raise ObservationError("/odom: NaN or infinite pose or twist")
    yaw = math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
    vx, vy = v.x, v.y
    if abs(yaw) > 1e-9:
        c, s = math.cos(yaw), math.sin(yaw)
        vx, vy = c * v.x - s * v.y, s * v.x + c * v.y
    return np.array([p.x, p.y]), np.array([vx, vy])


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

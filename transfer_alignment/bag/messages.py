"""Slotted objects with the field names, keyword constructors and defaults of the rclpy
messages of the contract (an unset field is built as rclpy builds it): what bag/cdr.py's
decoders return and what align-bag's output builder and the alignment node fill for its
encoders (building an rclpy message takes 2-30 us).
"""
from __future__ import annotations

_ZERO9 = (0.0,) * 9
_ZERO36 = (0.0,) * 36


class Time:
    __slots__ = ("sec", "nanosec")

    def __init__(self, sec: int = 0, nanosec: int = 0):
        self.sec = sec
        self.nanosec = nanosec


class Header:
    __slots__ = ("stamp", "frame_id")

    def __init__(self, stamp: Time | None = None, frame_id: str = ""):
        self.stamp = Time() if stamp is None else stamp
        self.frame_id = frame_id


class Vector3:
    """geometry_msgs/Vector3 (and Point: the same fields)."""

    __slots__ = ("x", "y", "z")

    def __init__(self, x: float = 0.0, y: float = 0.0, z: float = 0.0):
        self.x = x
        self.y = y
        self.z = z


class Quaternion:
    __slots__ = ("x", "y", "z", "w")

    def __init__(self, x: float = 0.0, y: float = 0.0, z: float = 0.0, w: float = 1.0):
        self.x = x
        self.y = y
        self.z = z
        self.w = w


class Imu:
    """sensor_msgs/Imu."""

    __slots__ = ("header", "orientation", "orientation_covariance", "angular_velocity",
                 "angular_velocity_covariance", "linear_acceleration",
                 "linear_acceleration_covariance")

    def __init__(self, header: Header | None = None, orientation: Quaternion | None = None,
                 orientation_covariance=_ZERO9, angular_velocity: Vector3 | None = None,
                 angular_velocity_covariance=_ZERO9, linear_acceleration: Vector3 | None = None,
                 linear_acceleration_covariance=_ZERO9):
        self.header = Header() if header is None else header
        self.orientation = Quaternion() if orientation is None else orientation
        self.orientation_covariance = orientation_covariance
        self.angular_velocity = Vector3() if angular_velocity is None else angular_velocity
        self.angular_velocity_covariance = angular_velocity_covariance
        self.linear_acceleration = (Vector3() if linear_acceleration is None
                                    else linear_acceleration)
        self.linear_acceleration_covariance = linear_acceleration_covariance


class Pose:
    __slots__ = ("position", "orientation")

    def __init__(self, position: Vector3 | None = None, orientation: Quaternion | None = None):
        self.position = Vector3() if position is None else position
        self.orientation = Quaternion() if orientation is None else orientation


class Twist:
    __slots__ = ("linear", "angular")

    def __init__(self, linear: Vector3 | None = None, angular: Vector3 | None = None):
        self.linear = Vector3() if linear is None else linear
        self.angular = Vector3() if angular is None else angular


class PoseWithCovariance:
    __slots__ = ("pose", "covariance")

    def __init__(self, pose: Pose | None = None, covariance=_ZERO36):
        self.pose = Pose() if pose is None else pose
        self.covariance = covariance


class TwistWithCovariance:
    __slots__ = ("twist", "covariance")

    def __init__(self, twist: Twist | None = None, covariance=_ZERO36):
        self.twist = Twist() if twist is None else twist
        self.covariance = covariance


class Odometry:
    """nav_msgs/Odometry."""

    __slots__ = ("header", "child_frame_id", "pose", "twist")

    def __init__(self, header: Header | None = None, child_frame_id: str = "",
                 pose: PoseWithCovariance | None = None,
                 twist: TwistWithCovariance | None = None):
        self.header = Header() if header is None else header
        self.child_frame_id = child_frame_id
        self.pose = PoseWithCovariance() if pose is None else pose
        self.twist = TwistWithCovariance() if twist is None else twist


class NavSatStatus:
    __slots__ = ("status", "service")

    def __init__(self, status: int = -2, service: int = 0):   # -2: STATUS_UNKNOWN
        self.status = status
        self.service = service


class NavSatFix:
    """sensor_msgs/NavSatFix."""

    __slots__ = ("header", "status", "latitude", "longitude", "altitude", "position_covariance",
                 "position_covariance_type")

    def __init__(self, header: Header | None = None, status: NavSatStatus | None = None,
                 latitude: float = 0.0, longitude: float = 0.0, altitude: float = 0.0,
                 position_covariance=_ZERO9, position_covariance_type: int = 0):
        self.header = Header() if header is None else header
        self.status = NavSatStatus() if status is None else status
        self.latitude = latitude
        self.longitude = longitude
        self.altitude = altitude
        self.position_covariance = position_covariance
        self.position_covariance_type = position_covariance_type


class Vector3Stamped:
    """geometry_msgs/Vector3Stamped."""

    __slots__ = ("header", "vector")

    def __init__(self, header: Header | None = None, vector: Vector3 | None = None):
        self.header = Header() if header is None else header
        self.vector = Vector3() if vector is None else vector


class Float64:
    """std_msgs/Float64."""

    __slots__ = ("data",)

    def __init__(self, data: float = 0.0):
        self.data = data


class KeyValue:
    """diagnostic_msgs/KeyValue."""

    __slots__ = ("key", "value")

    def __init__(self, key: str = "", value: str = ""):
        self.key = key
        self.value = value


class DiagnosticStatus:
    """diagnostic_msgs/DiagnosticStatus (``level`` a byte, as rclpy's).  Built by
    :meth:`from_texts` it holds its keys and value texts and makes the KeyValue list of
    ``values`` only when it is read (the encoder does not need it)."""

    __slots__ = ("level", "name", "message", "hardware_id", "_values", "_keys", "_texts")

    def __init__(self, level: bytes = b"\x00", name: str = "", message: str = "",
                 hardware_id: str = "", values: list | None = None):
        self.level = level
        self.name = name
        self.message = message
        self.hardware_id = hardware_id
        self._values = [] if values is None else values
        self._keys = self._texts = None

    @classmethod
    def from_texts(cls, level: bytes, name: str, message: str, hardware_id: str,
                   keys: tuple[str, ...], texts: list[str]) -> "DiagnosticStatus":
        """The status whose ``values`` are KeyValue(key, text) of ``keys`` and ``texts``."""
        st = cls.__new__(cls)
        st.level, st.name, st.message, st.hardware_id = level, name, message, hardware_id
        st._values, st._keys, st._texts = None, keys, texts
        return st

    @property
    def values(self) -> list:
        if self._values is None:
            self._values = list(map(KeyValue, self._keys, self._texts))
            self._keys = self._texts = None
        return self._values

    @values.setter
    def values(self, values: list) -> None:
        self._values = values
        self._keys = self._texts = None


class DiagnosticArray:
    """diagnostic_msgs/DiagnosticArray."""

    __slots__ = ("header", "status")

    def __init__(self, header: Header | None = None, status: list | None = None):
        self.header = Header() if header is None else header
        self.status = [] if status is None else status


class MultiArrayDimension:
    """std_msgs/MultiArrayDimension."""

    __slots__ = ("label", "size", "stride")

    def __init__(self, label: str = "", size: int = 0, stride: int = 0):
        self.label = label
        self.size = size
        self.stride = stride


class MultiArrayLayout:
    """std_msgs/MultiArrayLayout."""

    __slots__ = ("dim", "data_offset")

    def __init__(self, dim: list | None = None, data_offset: int = 0):
        self.dim = [] if dim is None else dim
        self.data_offset = data_offset


class Float64MultiArray:
    """std_msgs/Float64MultiArray."""

    __slots__ = ("layout", "data")

    def __init__(self, layout: MultiArrayLayout | None = None, data: list | None = None):
        self.layout = MultiArrayLayout() if layout is None else layout
        self.data = [] if data is None else data


#: The output message classes by their names in ros/convert.MessageTypes.
MESSAGE_CLASSES: dict[str, type] = {
    "Vector3Stamped": Vector3Stamped, "Float64": Float64, "Odometry": Odometry,
    "NavSatFix": NavSatFix, "DiagnosticStatus": DiagnosticStatus, "KeyValue": KeyValue,
}

"""The source layer of the two bridge nodes: where the master's and the slave's messages come
from.  A bridge node (:class:`BridgeNode`) owns its output publishers (``master/odometry``,
``master/fix``, ``master/imu`` or ``slave/imu``, the project's sensor QoS) and hands them to one
:class:`Source`, chosen by the ``source`` parameter from :data:`SOURCES`.  A device or network
source is one new Source subclass (its parameters in ``parameters(role)``) and one entry in
:data:`SOURCES`; nothing else changes.

``sim`` -- :class:`SimSource`: one simulated flight (``scenario``, ``seed``, ``group``).  Both
bridges simulate the same flight and each publishes its half, stamped ``start_time_s`` plus the
flight time.  They follow one clock:

- the master bridge drives it (``publish_clock``, its default): simulated time runs at ``rate``
  times the wall clock from the start of the flight, is published on ``/clock`` every
  ``1 / tick_hz`` wall seconds, and every master message whose stamp is not later is published
  at that tick;
- the slave bridge follows it (``follow_clock``, its default): at every ``/clock`` message it
  publishes every slave sample whose stamp is not later, so the two halves stay in step
  whatever the start-up order of the processes;
- with neither, a bridge paces itself by the wall clock at ``rate`` (a ``start_time_s`` later
  than the wall clock at start-up schedules the start at that wall time, so two bridges given
  the same one start together and publish wall-clock stamps at ``rate`` 1).

The flight starts ``start_delay_s`` after every data topic has ``wait_for_subscribers``
subscribers (and, publishing the clock, ``/clock`` has ``clock_subscribers``); until then the
clock stands at ``start_time_s`` and samples are held.  Nodes with ``use_sim_time`` follow the
same ``/clock``.  A rate factor of 5 plays the 100 s short flight in 20 s.

``topic`` -- :class:`TopicSource`: re-publishes a vendor driver's ``driver/odometry``,
``driver/fix``, ``driver/imu`` (remap them to the driver's names) in the graph's conventions:
NED world / FRD body converted to ENU / FLU (``ned`` for the master, ``frd`` for the slave),
``time_offset_s`` added to every stamp, frame ids set to the graph's, missing (all-zero)
covariances filled from the ``*_std_*`` parameters, and for the slave the nominal rotation of
the sensor in the slave body (``sensor_rpy_deg``).
"""
from __future__ import annotations

import math
import time
from abc import ABC, abstractmethod
from typing import Any, Callable, Iterator, Mapping

import numpy as np
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Imu, NavSatFix

from transfer_alignment.align.params import Param, ParameterError
from transfer_alignment.align.types import ImuSample, MasterNavSample
from transfer_alignment.nav import attitude

from . import convert as C
from .node_params import EXECUTOR_PARAMETER, FRAME_PARAMETERS
from .parameters import NodeParameters
from .qos import input_qos, sensor_publisher_qos

MASTER, SLAVE = "master", "slave"
#: The topics each role publishes: key -> (topic, message type).
ROLE_TOPICS: dict[str, dict[str, tuple[str, type]]] = {
    MASTER: {"odometry": ("master/odometry", Odometry), "fix": ("master/fix", NavSatFix),
             "imu": ("master/imu", Imu)},
    SLAVE: {"imu": ("slave/imu", Imu)},
}
CLOCK_TOPIC = "/clock"


class Source(ABC):
    """Produces one bridge's messages.  ``role``: 'master' or 'slave'; ``params``: validated
    values of :meth:`parameters` (and the frame parameters).  Raise ParameterError for a
    configuration that cannot work."""

    def __init__(self, role: str, params: Mapping[str, Any]):
        self.role = role
        self.params = params

    @classmethod
    def parameters(cls, role: str) -> tuple[Param, ...]:
        """The node parameters this source reads (names unique across :data:`SOURCES`)."""
        return ()

    @abstractmethod
    def start(self, node: Node, publishers: Mapping[str, Any]) -> None:
        """Begin publishing on ``publishers`` (ROLE_TOPICS key -> rclpy Publisher) using the
        node's timers, subscriptions or threads."""

    def stop(self) -> None:
        """Release what :meth:`start` created beyond the node's own entities."""


# ---------------------------------------------------------------------------- sim
def flight_geometry_params(truth) -> dict[str, Any]:
    """The aligner parameters a fair run of a simulated flight needs from its truth: lever arm
    (m, master FLU), nominal mounting (deg), master latency (s) and what the IMU samples are."""
    return {"lever_arm_m": [float(v) for v in truth.lever_arm_m],
            "slave_imu_sampling": truth.slave_imu_output,
            "master_imu_sampling": truth.master_imu_output,
            "mounting_rpy_deg": [math.degrees(float(v)) for v in truth.mounting_rpy_rad],
            "master_latency_s": float(truth.master_latency_s)}


def load_flight(params: Mapping[str, Any]):
    """The simulated Flight of the ``scenario``, ``seed`` (-1: the scenario's) and ``group``
    parameters; ParameterError naming ``scenario`` when it cannot be loaded."""
    from transfer_alignment.sim import load_scenario, simulate

    try:
        sc = load_scenario(params["scenario"])
    except (OSError, ValueError) as err:
        raise ParameterError("scenario", str(err)) from None
    seed = None if params["seed"] < 0 else params["seed"]
    return simulate(sc, seed=seed, group=params["group"])


class SimSource(Source):
    """One simulated flight, paced by the wall clock, driving or following ``/clock``
    (module docstring)."""

    @classmethod
    def parameters(cls, role: str) -> tuple[Param, ...]:
        return (
            Param("scenario", "short", "str", "sim source: scenario name (config/scenarios) or "
                  "YAML path; both bridges must use the same"),
            Param("seed", -1, "int", "sim source: random seed of the flight, -1 for the "
                  "scenario's", -1, 2**31 - 1),
            Param("group", 0, "int", "sim source: group number of the flight (paper_groups)",
                  0, 10**6),
            Param("rate", 1.0, "float", "sim source: simulated seconds per wall-clock second "
                  "when pacing or publishing the clock", 0.0, 1000.0, open_low=True),
            Param("publish_clock", role == MASTER, "bool", "sim source: drive /clock from this "
                  "bridge (the master's default)"),
            Param("follow_clock", role == SLAVE, "bool", "sim source: publish each sample when "
                  "/clock reaches its stamp (the slave's default)"),
            Param("start_time_s", 1000.0, "float", "sim source: stamp of the flight's t = 0, s "
                  "(the same in both bridges); later than the wall clock at start-up, it "
                  "schedules the start at that wall time", 0.0, 1e10, open_low=True),
            Param("start_delay_s", 1.0, "float", "sim source: wall seconds between the "
                  "subscribers being there and the start of the flight", 0.0, 3600.0),
            Param("wait_for_subscribers", 1, "int", "sim source: samples are held until every "
                  "data topic has this many subscribers", 0, 1000),
            Param("clock_subscribers", 1, "int", "sim source, publish_clock: the flight starts "
                  "when /clock has this many subscribers", 0, 1000),
            Param("tick_hz", 200.0, "float", "sim source: wall-clock rate of the pacing timer "
                  "and of /clock, Hz", 1.0, 10000.0),
        )

    def __init__(self, role: str, params: Mapping[str, Any]):
        super().__init__(role, params)
        if params["publish_clock"] and params["follow_clock"]:
            raise ParameterError("follow_clock", "cannot follow /clock while publishing it "
                                 "(publish_clock is true)")
        self.flight = load_flight(params)
        self._start_ns = C.stamp_to_ns(C.stamp_from_s(params["start_time_s"]))
        self._stamps_ns, self._make = self._messages()
        self._next = 0
        self._t0_wall: float | None = None   # time.time() of the flight's start
        self._node: Node | None = None
        self._publishers: Mapping[str, Any] = {}
        self._clock_pub = None
        self._finished = False

    # -------------------------------------------------------------- flight -> messages
    def _messages(self) -> tuple[list[int], Callable[[int], list]]:
        """Stamps (ns) of the role's publication instants and a builder of the messages due
        at instant i, as (ROLE_TOPICS key, message) pairs in publication order."""
        p, start = self.params, self.params["start_time_s"]
        if self.role == SLAVE:
            s = self.flight.slave
            stamps = s.t

            def make(i: int) -> list:
                sample = ImuSample(start + float(s.t[i]), s.gyro_flu[i], s.accel_flu[i])
                return [("imu", C.imu_to_msg(sample, p["slave_frame"]))]
        else:
            m = self.flight.master
            stamps = m.stamp
            origin = (float(m.lat[0]), float(m.lon[0]), float(m.h[0]))

            def make(i: int) -> list:
                t = start + float(stamps[i])
                imu = C.imu_to_msg(ImuSample(t, m.gyro_flu[i], m.accel_flu[i]),
                                   p["master_frame"])
                nav = MasterNavSample(t, m.q_flu_enu[i], m.v_enu[i], float(m.lat[i]),
                                      float(m.lon[i]), float(m.h[i]))
                odom = C.odometry_from_nav(nav, p["world_frame"], p["master_frame"], origin)
                w = odom.twist.twist.angular
                w.x, w.y, w.z = (float(v) for v in m.gyro_flu[i])
                return [("imu", imu), ("odometry", odom),
                        ("fix", C.fix_from_nav(nav, p["master_frame"]))]
        ns = [C.stamp_to_ns(C.stamp_from_s(start + float(t))) for t in stamps]
        return ns, make

    @classmethod
    def with_defaults(cls, role: str, **params) -> "SimSource":
        """A SimSource with the frame and sim parameters at their defaults but ``params``."""
        values = {p.name: p.default for p in (*FRAME_PARAMETERS, *cls.parameters(role))}
        values.update(params)
        return cls(role, values)

    def messages(self) -> Iterator[tuple[int, str, Any]]:
        """The whole flight as this bridge publishes it: (stamp ns, ROLE_TOPICS key,
        message) in publication order."""
        for i, ns in enumerate(self._stamps_ns):
            for key, msg in self._make(i):
                yield ns, key, msg

    # -------------------------------------------------------------- running
    def start(self, node: Node, publishers: Mapping[str, Any]) -> None:
        self._node, self._publishers = node, publishers
        p = self.params
        if p["publish_clock"]:
            self._clock_pub = node.create_publisher(ClockMsg, CLOCK_TOPIC, 10)
        if p["follow_clock"]:
            node.create_subscription(ClockMsg, CLOCK_TOPIC, self._on_clock,
                                     QoSProfile(depth=10,
                                                reliability=ReliabilityPolicy.BEST_EFFORT))
        else:
            node.create_timer(1.0 / p["tick_hz"], self._on_tick,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        n = len(self._stamps_ns)
        node.get_logger().info(
            f"sim source ({self.role}): scenario '{p['scenario']}' seed {self.flight.seed} "
            f"group {self.flight.group}, {n} instants from stamp {self._stamps_ns[0] * 1e-9:.3f}"
            f" s, " + ("driving /clock" if p["publish_clock"] else "following /clock"
                       if p["follow_clock"] else "wall-clock paced") + f" at rate {p['rate']:g}")

    def _subscribed(self) -> bool:
        need = self.params["wait_for_subscribers"]
        if any(pub.get_subscription_count() < need for pub in self._publishers.values()):
            return False
        return (self._clock_pub is None
                or self._clock_pub.get_subscription_count() >= self.params["clock_subscribers"])

    def _sim_now_ns(self) -> int | None:
        """Simulated time now (wall-clock paced), None before the start is settled."""
        p = self.params
        now = time.time()
        if self._t0_wall is None:
            if not self._subscribed():
                return None
            scheduled = p["start_time_s"] > now
            self._t0_wall = p["start_time_s"] if scheduled else now + p["start_delay_s"]
        if now < self._t0_wall:
            return None
        return self._start_ns + int((now - self._t0_wall) * p["rate"] * 1e9)

    def _on_tick(self) -> None:
        now_ns = self._sim_now_ns()
        if self._clock_pub is not None:
            self._clock_pub.publish(ClockMsg(clock=C.stamp_from_ns(
                self._start_ns if now_ns is None else now_ns)))
        if now_ns is not None:
            self._release(now_ns)

    def _on_clock(self, msg: ClockMsg) -> None:
        if self._t0_wall is None:
            if not self._subscribed():
                return
            self._t0_wall = time.time()
        self._release(C.stamp_to_ns(msg.clock))

    def _release(self, now_ns: int) -> None:
        """Publish every message due at or before ``now_ns``."""
        stamps, n, pubs = self._stamps_ns, len(self._stamps_ns), self._publishers
        i = self._next
        while i < n and stamps[i] <= now_ns:
            for key, msg in self._make(i):
                pubs[key].publish(msg)
            i += 1
        self._next = i
        if i == n and not self._finished:
            self._finished = True
            self._node.get_logger().info(f"sim source ({self.role}): flight published, "
                                         f"{n} instants")

    @property
    def finished(self) -> bool:
        """True once the whole flight is published."""
        return self._finished


# ---------------------------------------------------------------------------- topic
#: NED <-> ENU world axes and FRD <-> FLU body axes as matrices (each its own inverse).
_A_NED_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
_D_FRD_FLU = np.diag([1.0, -1.0, -1.0])


def _rotate_covariance(cov, R: np.ndarray):
    """R cov R^T of a row-major n*n covariance (n = 3 or 6: R applied per 3-block)."""
    c = np.asarray(cov, dtype=float)
    n = int(round(math.sqrt(c.size)))
    T = R if n == 3 else np.kron(np.eye(2), R)
    return (T @ c.reshape(n, n) @ T.T).reshape(-1)


def _fill(cov, stds: list[float]):
    """The covariance, or diag(std^2) when it is all zeros (unknown) and every std > 0."""
    c = np.asarray(cov, dtype=float)
    if c.any() or not all(s > 0.0 for s in stds):
        return cov
    return np.diag([s * s for s in stds]).reshape(-1)


def _shift(header, offset_ns: int) -> None:
    if offset_ns:
        header.stamp = C.stamp_from_ns(C.stamp_to_ns(header.stamp) + offset_ns)


class TopicSource(Source):
    """Re-publishes a vendor driver's topics in the graph's conventions (module docstring)."""

    @classmethod
    def parameters(cls, role: str) -> tuple[Param, ...]:
        common = (
            Param("time_offset_s", 0.0, "float", "topic source: added to every driver stamp, "
                  "s", -1e6, 1e6),
            Param("gyro_std_rad_s", 0.0, "float", "topic source: angular velocity standard "
                  "deviation for Imu messages without covariance, rad/s (0: leave unknown)",
                  0.0, 100.0),
            Param("accel_std_m_s2", 0.0, "float", "topic source: specific force standard "
                  "deviation for Imu messages without covariance, m/s^2 (0: leave unknown)",
                  0.0, 1000.0),
        )
        if role == SLAVE:
            return (Param("frd", False, "bool", "topic source: the driver's Imu is in FRD "
                          "axes"),
                    Param("sensor_rpy_deg", [0.0, 0.0, 0.0], "float[3]", "topic source: "
                          "nominal rotation of the sensor axes in the slave body (roll, pitch, "
                          "yaw about the body FLU axes, applied Z-Y-X, deg): v_body = R "
                          "v_sensor", -180.0, 180.0),
                    *common)
        return (Param("ned", False, "bool", "topic source: the driver's Odometry is NED world "
                      "/ FRD body and its Imu FRD"),
                *common,
                Param("position_std_m", 0.0, "float", "topic source: position standard "
                      "deviation for messages without covariance, m (0: leave unknown)",
                      0.0, 1e6),
                Param("velocity_std_m_s", 0.0, "float", "topic source: velocity standard "
                      "deviation for Odometry without twist covariance, m/s (0: leave unknown)",
                      0.0, 1e3),
                Param("attitude_std_deg", 0.0, "float", "topic source: attitude standard "
                      "deviation for Odometry without pose covariance, deg (0: leave unknown)",
                      0.0, 180.0))

    def __init__(self, role: str, params: Mapping[str, Any]):
        super().__init__(role, params)
        p = params
        self._offset_ns = int(round(p["time_offset_s"] * 1e9))
        self._frd = p["frd"] if role == SLAVE else p["ned"]
        R = np.eye(3)
        if role == SLAVE and any(p["sensor_rpy_deg"]):
            r, pch, y = (math.radians(v) for v in p["sensor_rpy_deg"])
            R = attitude.dcm_from_zyx(y, pch, r)
        #: sensor (FLU after the FRD swap) -> body FLU; None when identity.
        self._R = None if np.array_equal(R, np.eye(3)) else R
        self._q_body_sensor = None
        if self._R is not None:     # scipy.spatial only here: 0.1 s of every start
            from scipy.spatial.transform import Rotation

            self._q_body_sensor = tuple(Rotation.from_matrix(self._R.T).as_quat().tolist())
        self._frame = p["slave_frame"] if role == SLAVE else p["master_frame"]

    def start(self, node: Node, publishers: Mapping[str, Any]) -> None:
        self._publishers = publishers
        node.create_subscription(Imu, "driver/imu", self._on_imu, input_qos())
        if self.role == MASTER:
            node.create_subscription(Odometry, "driver/odometry", self._on_odometry,
                                     input_qos())
            node.create_subscription(NavSatFix, "driver/fix", self._on_fix, input_qos())
        node.get_logger().info(f"topic source ({self.role}): driver/* -> "
                               + ", ".join(t for t, _ in ROLE_TOPICS[self.role].values()))

    def convert_imu(self, msg: Imu) -> Imu:
        """The driver's Imu in place: stamp offset, FRD -> FLU, sensor -> body, frame id,
        missing covariances filled."""
        p = self.params
        _shift(msg.header, self._offset_ns)
        msg.header.frame_id = self._frame
        w, a = msg.angular_velocity, msg.linear_acceleration
        has_q = msg.orientation_covariance[0] != -1.0
        M = _D_FRD_FLU if self._frd else None
        if self._R is not None:
            M = self._R if M is None else self._R @ M
        if M is not None:
            w.x, w.y, w.z = (float(v) for v in M @ (w.x, w.y, w.z))
            a.x, a.y, a.z = (float(v) for v in M @ (a.x, a.y, a.z))
            msg.angular_velocity_covariance = _rotate_covariance(msg.angular_velocity_covariance,
                                                                 M)
            msg.linear_acceleration_covariance = _rotate_covariance(
                msg.linear_acceleration_covariance, M)
            if has_q:
                o = msg.orientation
                q = (o.x, o.y, o.z, o.w)
                if self._frd:
                    q = C.quat_flu_enu_from_frd_ned(q)
                    msg.orientation_covariance = _rotate_covariance(msg.orientation_covariance,
                                                                    _A_NED_ENU)
                if self._q_body_sensor is not None:
                    q = C.quat_multiply(q, self._q_body_sensor)
                o.x, o.y, o.z, o.w = q
        msg.angular_velocity_covariance = _fill(msg.angular_velocity_covariance,
                                                3 * [p["gyro_std_rad_s"]])
        msg.linear_acceleration_covariance = _fill(msg.linear_acceleration_covariance,
                                                   3 * [p["accel_std_m_s2"]])
        return msg

    def convert_odometry(self, msg: Odometry) -> Odometry:
        """The driver's Odometry in place: stamp offset, NED/FRD -> ENU/FLU, frame ids,
        missing covariances filled."""
        p = self.params
        _shift(msg.header, self._offset_ns)
        msg.header.frame_id, msg.child_frame_id = p["world_frame"], p["master_frame"]
        if self._frd:
            pp, tw = msg.pose.pose, msg.twist.twist
            o = pp.orientation
            o.x, o.y, o.z, o.w = C.quat_flu_enu_from_frd_ned((o.x, o.y, o.z, o.w))
            pos = pp.position
            pos.x, pos.y, pos.z = C.ned_to_enu(pos.x, pos.y, pos.z)
            for v in (tw.linear, tw.angular):
                v.x, v.y, v.z = C.frd_to_flu(v.x, v.y, v.z)
            msg.pose.covariance = _rotate_covariance(msg.pose.covariance, _A_NED_ENU)
            msg.twist.covariance = _rotate_covariance(msg.twist.covariance, _D_FRD_FLU)
        att = math.radians(p["attitude_std_deg"])
        msg.pose.covariance = _fill(msg.pose.covariance, 3 * [p["position_std_m"]]
                                    + 3 * [att])
        msg.twist.covariance = _fill(msg.twist.covariance, 3 * [p["velocity_std_m_s"]]
                                     + 3 * [p["gyro_std_rad_s"]])
        return msg

    def convert_fix(self, msg: NavSatFix) -> NavSatFix:
        """The driver's NavSatFix in place: stamp offset, frame id, covariance filled when of
        type UNKNOWN."""
        _shift(msg.header, self._offset_ns)
        msg.header.frame_id = self.params["master_frame"]
        sd = self.params["position_std_m"]
        if msg.position_covariance_type == NavSatFix.COVARIANCE_TYPE_UNKNOWN and sd > 0.0:
            msg.position_covariance = np.diag([sd * sd] * 3).reshape(-1)
            msg.position_covariance_type = NavSatFix.COVARIANCE_TYPE_DIAGONAL_KNOWN
        return msg

    def _on_imu(self, msg: Imu) -> None:
        self._publishers["imu"].publish(self.convert_imu(msg))

    def _on_odometry(self, msg: Odometry) -> None:
        self._publishers["odometry"].publish(self.convert_odometry(msg))

    def _on_fix(self, msg: NavSatFix) -> None:
        self._publishers["fix"].publish(self.convert_fix(msg))


#: The sources a bridge can use, by the value of its ``source`` parameter.
SOURCES: dict[str, type[Source]] = {"sim": SimSource, "topic": TopicSource}


def bridge_parameters(role: str) -> tuple[Param, ...]:
    """Every node-only parameter of a bridge of ``role``: frames, ``source``, each source's,
    the executor."""
    out: dict[str, Param] = {p.name: p for p in FRAME_PARAMETERS}
    out["source"] = Param("source", "sim", "str", "where the messages come from",
                          choices=tuple(SOURCES))
    for cls in SOURCES.values():
        for p in cls.parameters(role):
            if p.name in out:
                raise ValueError(f"parameter {p.name!r} defined twice")
            out[p.name] = p
    out[EXECUTOR_PARAMETER.name] = EXECUTOR_PARAMETER
    return tuple(out.values())


class BridgeNode(Node):
    """A bridge: its role's publishers and the Source its ``source`` parameter names.
    ParameterError at construction for a refused parameter."""

    def __init__(self, node_name: str, role: str, **kwargs):
        super().__init__(node_name, **kwargs)
        self.role = role
        self.parameters = NodeParameters(self, extra=bridge_parameters(role), aligner=False)
        values = self.parameters.values
        self.outputs = {key: self.create_publisher(kind, topic, sensor_publisher_qos())
                        for key, (topic, kind) in ROLE_TOPICS[role].items()}
        self.source = SOURCES[values["source"]](role, values)
        self.source.start(self, self.outputs)

    def destroy_node(self) -> None:
        self.source.stop()
        super().destroy_node()

"""PX4's side of a SITL flight (flight.py's :class:`~.flight.Autopilot`): the simulator_mavlink bridge over
TCP (px4_bridge.py), PX4's process (px4.py) with the MAVion's parameters, MAVLink over UDP where PX4's
onboard link sends, the mission uploaded without its home item and started with MAV_CMD_MISSION_START
(mission mode and arming in one command), PX4's own log (.ulg)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from . import mission as missions
from . import px4_params
from .environment import wind_table
from .config import Config, SitlError, data_file, keep_newest
from .geomagnetic import field
from .instances import TCP, UDP, port_free
from .mavlink import Dialect, Link, LinkError, mavlink
from .mixer import Mixer, load_px4_mixer
from .px4 import (MAX_INSTANCE, ONBOARD_PORT, ONBOARD_REMOTE, QGC_PORT, SIM_PORT, UNUSABLE_INSTANCES, Build, Px4,
                  bound_ports, find_build)
from .px4_bridge import Px4Bridge
from .session import Session

DEFAULT_PARAMS = "mavion-px4.params"
DEFAULT_MISSION = "circuit.plan"
MESSAGE_RATE = 10.0   # Hz (simulated) of HEARTBEAT, EXTENDED_SYS_STATE, MISSION_CURRENT (the phase of the rows), SYSTEM_TIME
TELEMETRY_LAG = 0.3   # s (simulated): the most the bridge runs ahead of PX4's telemetry (Session.keep_up)
START_PATIENCE = 20.0   # s (simulated): how long a refused mission start is asked again
# the streams of PX4's onboard link the bridge does not read (turned off: SET_MESSAGE_INTERVAL -1)
QUIET_STREAMS = (30, 105, 31, 33, 32, 331, 290, 291, 141, 83, 85, 36, 74, 111)
# ATTITUDE, HIGHRES_IMU, ATTITUDE_QUATERNION, GLOBAL_POSITION_INT, LOCAL_POSITION_NED, ODOMETRY, ESC_INFO,
# ESC_STATUS, ALTITUDE, ATTITUDE_TARGET, POSITION_TARGET_LOCAL_NED, SERVO_OUTPUT_RAW, VFR_HUD, TIMESYNC


def _custom(main: int, sub: int = 0) -> int:
    return (main << 16) | (sub << 24)


# PX4's flight modes as HEARTBEAT.custom_mode (commander/px4_custom_mode.h: main mode, AUTO's sub modes)
PX4_MODES: dict[int, str] = {
    _custom(1): "MANUAL", _custom(2): "ALTCTL", _custom(3): "POSCTL", _custom(5): "ACRO", _custom(6): "OFFBOARD",
    _custom(7): "STABILIZED", _custom(4, 1): "AUTO.READY", _custom(4, 2): "AUTO.TAKEOFF", _custom(4, 3): "AUTO.LOITER",
    _custom(4, 4): "AUTO.MISSION", _custom(4, 5): "AUTO.RTL", _custom(4, 6): "AUTO.LAND",
    _custom(4, 10): "AUTO.VTOL_TAKEOFF",
}


def dialect(instance: int) -> Dialect:
    return Dialect(name="PX4", system=instance + 1, component=1, modes=PX4_MODES, gcs_heartbeat=True)


class Px4Autopilot:
    name = "PX4"
    log_suffix = ".ulg"
    frame_rate = 250.0        # IMU_INTEG_RATE: one HIL_SENSOR, one answer
    waits_for = "HIL_ACTUATOR_CONTROLS answer"

    def __init__(self) -> None:
        self.build: Build | None = None
        self.params: dict[str, float] = {}
        self.process: Px4 | None = None

    # --- before anything starts -------------------------------------------------------------------------
    def prepare(self, cfg: Config) -> None:
        self.frame_rate = cfg.environment.sensors.rate
        if not 0 <= cfg.instance <= MAX_INSTANCE:
            raise SitlError(f"instance {cfg.instance} must be within 0 to {MAX_INSTANCE} (ports 4560 + N, 14540 + N, "
                            "18570 + N, ...)")
        if cfg.instance in UNUSABLE_INSTANCES:
            raise SitlError(f"instance {cfg.instance} is not used: its MAVLink port 14540 + {cfg.instance} is "
                            f"{QGC_PORT}, QGroundControl's, where every PX4 sends its ground-station link; "
                            "take another")
        files = tuple(cfg.defaults) or (data_file(DEFAULT_PARAMS),)
        try:
            self.params = px4_params.load(files)
        except px4_params.Px4ParamsError as e:
            raise SitlError(str(e)) from None
        if not cfg.attach:
            from .px4 import Px4Error

            try:
                self.build = find_build(cfg.px4)
            except Px4Error as e:
                raise SitlError(str(e)) from None
            try:
                px4_params.check(self.params, self.build.romfs, ", ".join(str(f) for f in files))
            except px4_params.Px4ParamsError as e:
                raise SitlError(str(e)) from None
        sim = SIM_PORT + cfg.instance
        if not port_free(sim, TCP):
            raise SitlError(f"TCP port {sim} (PX4's simulator port of instance {cfg.instance}) is in use: another "
                            "bridge or simulator runs; pick another instance (-I)")
        if not cfg.attach:
            for port, kind in bound_ports(cfg.instance)[1:]:
                if not port_free(port, kind):
                    raise SitlError(f"{'UDP' if kind == UDP else 'TCP'} port {port} (a MAVLink port of PX4 instance "
                                    f"{cfg.instance}) is in use: another PX4 runs; pick another instance (-I)")

    def mixer(self, cfg: Config) -> Mixer:
        return load_px4_mixer(cfg.mixer)

    def mission(self, cfg: Config) -> tuple[list, list[int]]:
        if cfg.mission is None:
            return [], []
        items = missions.load(cfg.mission)
        upload = missions.check_px4(items, str(cfg.mission))
        return upload, [it.command for it in upload]

    # --- the bridge and the process -----------------------------------------------------------------------
    def open_bridge(self, cfg: Config, u, mixer: Mixer, start: dict[str, float], record_every: int) -> Px4Bridge:  # type: ignore[no-untyped-def]
        env, home = cfg.environment, cfg.home
        mag = field(home.lat, home.lon, home.alt, env.sensors.mag_year).ned
        return Px4Bridge(u, cfg.loop_library, mixer, start, wind_table(env), mag, port=SIM_PORT + cfg.instance,
                         home=home, sensors=env.sensors,
                         record_every=record_every, spin_us=cfg.spin_us, speed=cfg.speedup)

    def idle_reason(self, bridge: object, timeout: float) -> str | None:
        return bridge.timeout_reason(timeout) if isinstance(bridge, Px4Bridge) else None

    def start(self, cfg: Config, work: Path) -> None:
        assert self.build is not None
        self.process = Px4(self.build, work, cfg.instance, dict(self.params))
        self.process.start()
        cfg.say(f"PX4 SITL {self.build.binary} started (instance {cfg.instance}: simulator tcp:127.0.0.1:"
                f"{SIM_PORT + cfg.instance}, MAVLink udp:127.0.0.1:{ONBOARD_REMOTE + cfg.instance})")

    def _alive(self) -> Callable[[], bool]:
        return self.process.alive if self.process is not None else (lambda: True)

    def connect(self, cfg: Config, session: Session) -> Link:
        return Link(ONBOARD_REMOTE + cfg.instance, lambda: session.t, self._alive(), guard=session.guard,
                    dialect=dialect(cfg.instance), udp=True, peer=ONBOARD_PORT + cfg.instance)

    # --- the mission ------------------------------------------------------------------------------------
    def fly(self, link: Link, session: Session, items: list, cfg: Config) -> None:
        link.wait(lambda s: s.heartbeats > 0, "PX4's first heartbeat", 60.0)
        # PX4's onboard link streams estimator and attitude messages at 30-50 Hz of simulated time, many times
        # that in wall time: what the reader does not need is turned off, so that what it needs is not lost
        for msg in QUIET_STREAMS:
            link.send_command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (msg, -1))
        for msg in (mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, mavlink.MAVLINK_MSG_ID_HEARTBEAT,
                    mavlink.MAVLINK_MSG_ID_MISSION_CURRENT, mavlink.MAVLINK_MSG_ID_SYSTEM_TIME):
            try:   # (PX4 refuses a MISSION_CURRENT stream on its onboard link: it sends one on every change)
                link.message_interval(msg, MESSAGE_RATE)
            except LinkError:
                pass
        # PX4's onboard link is a thread of its own that lockstep does not wait for: on a loaded machine its
        # state (the phase of the rows) can come late (the likely cause of a CI campaign flight whose transition
        # and first 25 m of circuit were labelled take-off); its SYSTEM_TIME carries PX4's clock, the bridge's
        session.keep_up(TELEMETRY_LAG)
        link.wait(lambda s: s.prearm_ok and s.gps_fix >= 3, "PX4's pre-arm checks (estimator, GPS)",
                  cfg.ready_timeout)
        link.upload_mission(items)
        cfg.say(f"t = {session.t:6.1f} s: mission of {len(items)} items uploaded; mission mode, arming")
        # PX4 checks an uploaded mission's feasibility after it has acknowledged it, and its arming checks may
        # still be settling: a refusal is asked again, once a simulated second, for START_PATIENCE s
        # (and a lost answer -- PX4's link is UDP -- is no failure when PX4 flies the mission: armed in it)
        mission_mode = link.dialect.mode_number("AUTO.MISSION")
        flying = lambda s: s.armed and s.mode == mission_mode  # noqa: E731
        deadline = session.t + START_PATIENCE
        while not flying(link.state):
            try:
                link.command(mavlink.MAV_CMD_MISSION_START, (0, len(items) - 1),
                             "the mission start (MAV_CMD_MISSION_START)", sim_timeout=2.0)
                break
            except LinkError as e:
                if session.t > deadline or not ("refused" in str(e) or "timed out" in str(e)):
                    raise
                link.wait(flying, "", 1.0, quiet=True)
        link.wait(lambda s: s.armed, "the vehicle to arm", 10.0)

    def serve(self, cfg: Config, session: Session) -> tuple[Link | None, Callable[[], None]]:
        port = ONBOARD_REMOTE + cfg.instance
        if cfg.attach:
            cfg.say(f"serving PX4's simulator link on tcp:127.0.0.1:{SIM_PORT + cfg.instance}; Ctrl-C ends")
        else:
            cfg.say("serving: connect QGroundControl (it listens on udp 14550, where PX4 sends); Ctrl-C ends")
        try:
            link = Link(port, lambda: session.t, self._alive(), dialect=dialect(cfg.instance), udp=True,
                        peer=ONBOARD_PORT + cfg.instance)
        except LinkError:   # (the port is another program's: the phase stays "ground")
            return None, lambda: None
        session.set_state(link.state)
        return link, lambda: None

    def finish_log(self, work: Path) -> None:
        """Nothing to wait for: PX4's logger writes its ULog out as it stops (px4-shutdown)."""

    def keep_log(self, work: Path, dest: Path) -> Path | None:
        """PX4's newest ULog of the run (rootfs/log/<date>/<time>.ulg) copied to ``dest`` atomically."""
        logs = list((work / "rootfs" / "log").rglob("*.ulg")) if (work / "rootfs" / "log").is_dir() else []
        return keep_newest(logs, dest)

"""Which DDS transport this package's processes use: UDPv4 only, no shared memory (set before rclpy.init).

Why. Fast DDS's shared-memory transport (on by default, and always on with
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` in rmw_fastrtps 8.4) runs a health check the first time a
participant sends to another participant's port (`SharedMemGlobal::open_port` → `Port::healthy_check`): when
that port's listener has waited idle since the watchdog last verified it, the check sleeps the port's
``healthy_check_timeout_ms / 3`` = 333 ms (until 1 s has passed) inside open_port, under the port's named mutex;
the driver's main thread, publishing, sat in one futex wait for 329 ms then. Measured here (README "DDS transport"):
with every participant of ours on shared memory, 12 subscribers joining the realtime driver one after another
stalled its 1 kHz loop for 151-344 sample periods in 4 of 9 runs — a user starting ``ros2 topic echo
joint_states`` could stop the servo loop for a third of a second, and the bus watchdog cuts the current after
100 ms — and in bench/bench_transport.py an observer lost 333-335 ms of states in 3 of 8 rounds; on UDPv4 in
none of 8 (longest gap 6.6 ms), with the same loop latency (p50 0.54 against 0.53 ms). A subscriber that keeps
shared memory can still stall itself (its own sends to a newcomer); this package's observers (the recorder, the
demo, the tests' probes) use UDPv4 too.

What `configure` does to this process's environment (children inherit it), unless
``OMX_DDS_TRANSPORT=middleware`` or the user already chose (a Fast DDS profile file in
``FASTRTPS_DEFAULT_PROFILES_FILE`` / ``FASTDDS_DEFAULT_PROFILES_FILE`` / ``./DEFAULT_FASTRTPS_PROFILES.xml``,
``FASTDDS_BUILTIN_TRANSPORTS``, another RMW, or the deprecated ``ROS_LOCALHOST_ONLY=1``):
- discovery range SUBNET, SYSTEM_DEFAULT or unset: ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4`` (discovery unchanged);
- LOCALHOST: the same participant rmw_fastrtps builds for LOCALHOST (no multicast, unicast discovery to
  127.0.0.1 and ``ROS_STATIC_PEERS``, 32 peers per host) without its shared-memory transport, as a profile
  file (`localhost_profile`) with ``ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT`` so rmw leaves it as is.
  Participants of other programs on LOCALHOST discover it and talk to it over UDP;
- OFF: nothing (no peers).
No rclpy here: it must run before rclpy.init.
"""
from __future__ import annotations

import hashlib
import os
import socket
import tempfile
from pathlib import Path
from typing import MutableMapping, Optional

__all__ = ["TRANSPORT_ENV", "UDPV4", "UDPV4_LOCALHOST", "configure", "localhost_profile"]

#: "udp" (default): UDPv4 only; "middleware": leave Fast DDS as configured (shared memory included)
TRANSPORT_ENV = "OMX_DDS_TRANSPORT"
_USER_PROFILE_ENV = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")
_FASTRTPS_RMWS = ("", "rmw_fastrtps_cpp", "rmw_fastrtps_dynamic_cpp")
#: what `configure` returns when it put UDPv4 in force (the nodes' `dds_transport` diagnostics)
UDPV4 = "UDPv4 (no shared memory)"
UDPV4_LOCALHOST = "UDPv4 (LOCALHOST discovery, no shared memory)"
_PROFILE_PREFIX = "omx_fastdds_udpv4_"       # the profile files `configure` writes (and recognises)
#: rmw_fastrtps' LOCALHOST range: UDP initial peers per host (its udp_transport->maxInitialPeersRange)
LOCALHOST_PEERS_RANGE = 32

_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<!-- omx_control (omx_control/ros/transport.py): rmw_fastrtps' LOCALHOST participant without shared memory -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>omx_udpv4</transport_id>
      <type>UDPv4</type>
      <maxInitialPeersRange>{peers_range}</maxInitialPeersRange>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="omx_localhost_udpv4" is_default_profile="true">
    <rtps>
      <builtin>
        <metatrafficUnicastLocatorList>
          <locator><udpv4/></locator>
        </metatrafficUnicastLocatorList>
        <initialPeersList>
{peers}        </initialPeersList>
      </builtin>
      <userTransports><transport_id>omx_udpv4</transport_id></userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
"""


def localhost_profile(peer_addresses) -> str:
    """The Fast DDS XML profile of a LOCALHOST-range participant on UDPv4 only; `peer_addresses`: IPv4 strings
    (127.0.0.1 first, then the resolved ROS_STATIC_PEERS)."""
    peers = "".join(f"          <locator><udpv4><address>{a}</address></udpv4></locator>\n" for a in peer_addresses)
    return _PROFILE.format(peers_range=LOCALHOST_PEERS_RANGE, peers=peers)


def _profile_path(text: str) -> Path:
    """The profile written once per user and content under the temp dir (read by Fast DDS when a participant is
    made). OSError when it cannot be written."""
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    path = Path(tempfile.gettempdir()) / f"{_PROFILE_PREFIX}{os.getuid()}_{digest}.xml"
    if not path.is_file() or path.read_text() != text:
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(text)
        os.replace(tmp, path)
    return path


def _static_peers(environ) -> Optional[list]:
    """ROS_STATIC_PEERS (';'-separated names or IPv4s) resolved to IPv4, as rmw_fastrtps does; None if one fails
    (then rmw's own error says which)."""
    out = []
    for name in (p.strip() for p in environ.get("ROS_STATIC_PEERS", "").split(";")):
        if not name:
            continue
        try:
            out.append(socket.gethostbyname(name))
        except OSError:
            return None
    return out


def configure(environ: Optional[MutableMapping[str, str]] = None, cwd: Optional[Path] = None) -> str:
    """Make the participants this process creates from now on use UDPv4 only (see the module doc). Changes
    `environ` (default os.environ); returns what is in force, for diagnostics, e.g. "UDPv4 (LOCALHOST
    discovery, no shared memory)" (UDPV4_LOCALHOST) or "middleware default (OMX_DDS_TRANSPORT=middleware)"."""
    env = os.environ if environ is None else environ
    choice = env.get(TRANSPORT_ENV, "udp").strip().lower() or "udp"
    if choice == "middleware":
        return f"middleware default ({TRANSPORT_ENV}=middleware)"
    if choice != "udp":
        return f"middleware default ({TRANSPORT_ENV}={env[TRANSPORT_ENV]!r} unknown: expected udp or middleware)"
    rmw = env.get("RMW_IMPLEMENTATION", "")
    if rmw not in _FASTRTPS_RMWS:
        return f"middleware default (RMW_IMPLEMENTATION={rmw})"
    for name in _USER_PROFILE_ENV:
        if env.get(name):
            if not Path(env[name]).name.startswith(_PROFILE_PREFIX):
                return f"middleware default ({name} set)"
            if env.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "").strip() == "LOCALHOST":
                env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SYSTEM_DEFAULT"   # ours, but LOCALHOST was set again
            return UDPV4_LOCALHOST
    if (Path.cwd() if cwd is None else cwd).joinpath("DEFAULT_FASTRTPS_PROFILES.xml").is_file():
        return "middleware default (./DEFAULT_FASTRTPS_PROFILES.xml)"
    if env.get("FASTDDS_BUILTIN_TRANSPORTS") == "UDPv4":
        return UDPV4
    if env.get("FASTDDS_BUILTIN_TRANSPORTS"):
        return f"middleware default (FASTDDS_BUILTIN_TRANSPORTS={env['FASTDDS_BUILTIN_TRANSPORTS']})"
    if env.get("ROS_LOCALHOST_ONLY", "") == "1":
        return "middleware default (ROS_LOCALHOST_ONLY=1 forces rmw's LOCALHOST transports)"
    reach = env.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "").strip()
    if reach == "OFF":
        return "middleware default (discovery OFF)"
    if reach == "LOCALHOST":
        peers = _static_peers(env)
        if peers is None:
            return "middleware default (a ROS_STATIC_PEERS name did not resolve)"
        try:
            profile = _profile_path(localhost_profile(["127.0.0.1", *peers]))
        except OSError as exc:
            return f"middleware default (profile not written: {exc})"
        env[_USER_PROFILE_ENV[0]] = str(profile)
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SYSTEM_DEFAULT"
        return UDPV4_LOCALHOST
    if reach in ("", "SUBNET", "SYSTEM_DEFAULT"):
        env["FASTDDS_BUILTIN_TRANSPORTS"] = "UDPv4"
        return UDPV4
    return f"middleware default (ROS_AUTOMATIC_DISCOVERY_RANGE={reach!r})"

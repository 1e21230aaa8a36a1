"""omx_control.ros.transport: this package's participants use UDPv4 only (no Fast DDS shared memory).

The reason (module doc): the shared-memory transport's health check of a newly seen participant's port sleeps
333 ms in the sending process, and the realtime driver's loop stalled for that long when subscribers joined.
Rules first (pure functions of an environment), then the nodes: the driver started with plain LOCALHOST
discovery has no shared-memory thread and still serves a subscriber that keeps shared memory on; and
subscribers joining one by one never stall its loop (bench/bench_transport.py repeats that against shared
memory in one run).
"""
from __future__ import annotations

import os
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from helpers.joiners import OUTSIDE_TOOL_ENV, join, subscribe
from helpers.loop_harness import RealtimeLoop
from omx_control.ros.transport import (LOCALHOST_PEERS_RANGE, TRANSPORT_ENV, UDPV4, UDPV4_LOCALHOST, configure,
                                       localhost_profile)

NS = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}


def _configure(env, tmp_path):
    return configure(env, cwd=tmp_path)


def test_localhost_becomes_rmw_localhost_participant_without_shared_memory(tmp_path):
    """LOCALHOST: a profile like rmw_fastrtps 8.4's LOCALHOST participant (unicast discovery, 127.0.0.1 as initial
    peer, 32 peers per host), UDPv4 the only transport, and SYSTEM_DEFAULT so rmw adds no transport of its own."""
    env = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    assert _configure(env, tmp_path) == UDPV4_LOCALHOST == "UDPv4 (LOCALHOST discovery, no shared memory)"
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SYSTEM_DEFAULT"
    root = ET.parse(env["FASTRTPS_DEFAULT_PROFILES_FILE"]).getroot()
    assert [t.text for t in root.findall(".//f:transport_descriptor/f:type", NS)] == ["UDPv4"]
    assert root.find(".//f:maxInitialPeersRange", NS).text == str(LOCALHOST_PEERS_RANGE) == "32"
    assert root.find(".//f:useBuiltinTransports", NS).text == "false"
    assert [a.text for a in root.findall(".//f:initialPeersList//f:address", NS)] == ["127.0.0.1"]
    assert root.find(".//f:metatrafficMulticastLocatorList", NS) is None          # no multicast discovery
    assert root.find(".//f:metatrafficUnicastLocatorList/f:locator/f:udpv4", NS) is not None
    assert root.find(".//f:participant", NS).get("is_default_profile") == "true"
    # idempotent, also when someone sets LOCALHOST again afterwards (conftest's domain helper does)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    profile = env["FASTRTPS_DEFAULT_PROFILES_FILE"]
    assert _configure(env, tmp_path).startswith("UDPv4")
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SYSTEM_DEFAULT" and env["FASTRTPS_DEFAULT_PROFILES_FILE"] == profile


def test_localhost_static_peers_are_initial_peers_after_localhost(tmp_path):
    env = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_STATIC_PEERS": "192.168.7.3; 10.0.0.9"}
    _configure(env, tmp_path)
    root = ET.parse(env["FASTRTPS_DEFAULT_PROFILES_FILE"]).getroot()
    assert [a.text for a in root.findall(".//f:initialPeersList//f:address", NS)] == \
        ["127.0.0.1", "192.168.7.3", "10.0.0.9"]
    assert localhost_profile(["127.0.0.1"]) != localhost_profile(["127.0.0.1", "10.0.0.9"])


@pytest.mark.parametrize("reach", ["", "SUBNET", "SYSTEM_DEFAULT"])
def test_subnet_and_default_ranges_keep_discovery_and_drop_shared_memory(tmp_path, reach):
    env = {"ROS_AUTOMATIC_DISCOVERY_RANGE": reach} if reach else {}
    assert _configure(env, tmp_path) == UDPV4 == "UDPv4 (no shared memory)"
    assert env["FASTDDS_BUILTIN_TRANSPORTS"] == "UDPv4"
    assert env.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "") == reach and "FASTRTPS_DEFAULT_PROFILES_FILE" not in env
    assert _configure(env, tmp_path) == UDPV4                                # a child of ours: the same


@pytest.mark.parametrize("env, why", [
    ({TRANSPORT_ENV: "middleware", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}, "OMX_DDS_TRANSPORT=middleware"),
    ({"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"}, "RMW_IMPLEMENTATION=rmw_cyclonedds_cpp"),
    ({"FASTRTPS_DEFAULT_PROFILES_FILE": "/etc/my.xml"}, "FASTRTPS_DEFAULT_PROFILES_FILE set"),
    ({"FASTDDS_DEFAULT_PROFILES_FILE": "/etc/my.xml"}, "FASTDDS_DEFAULT_PROFILES_FILE set"),
    ({"FASTDDS_BUILTIN_TRANSPORTS": "SHM"}, "FASTDDS_BUILTIN_TRANSPORTS=SHM"),
    ({"ROS_LOCALHOST_ONLY": "1"}, "ROS_LOCALHOST_ONLY=1"),
    ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "OFF"}, "discovery OFF"),
    ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_STATIC_PEERS": "no-such-host.invalid"}, "did not resolve"),
    ({TRANSPORT_ENV: "shm"}, "unknown"),
])
def test_a_users_own_middleware_choice_is_left_alone(tmp_path, env, why):
    before = dict(env)
    said = _configure(env, tmp_path)
    assert said.startswith("middleware default (") and why in said
    assert env == before


def test_an_unwritable_temp_dir_leaves_the_middleware_default(tmp_path, monkeypatch):
    import tempfile
    monkeypatch.setattr(tempfile, "gettempdir", lambda: str(tmp_path / "missing"))
    env = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    assert _configure(env, tmp_path).startswith("middleware default (profile not written: ")
    assert env == {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}


def test_a_profile_file_in_the_working_directory_is_left_alone(tmp_path):
    (tmp_path / "DEFAULT_FASTRTPS_PROFILES.xml").write_text("<profiles/>")
    env = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    assert "DEFAULT_FASTRTPS_PROFILES.xml" in _configure(env, tmp_path)
    assert env == {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}


# ---------------------------------------------------------------------------------------------- the nodes
def _thread_names(pid):
    return sorted({Path(f"/proc/{pid}/task/{t}/comm").read_text().strip() for t in os.listdir(f"/proc/{pid}/task")})


def test_driver_on_plain_localhost_has_no_shared_memory_and_serves_a_shared_memory_subscriber(launch, tmp_path):
    """The driver started as an outside tool would be (LOCALHOST, no profile) configures itself (no dds.shm.*
    thread), and a subscriber that keeps rmw's LOCALHOST transports (shared memory + UDP) still receives its states
    (over UDP)."""
    driver = launch("omx_driver", "--ros-args", "--params-file", str(Path(__file__).parents[1] / "config" /
                                                                   "driver.yaml"), env=OUTSIDE_TOOL_ENV)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not any(n.startswith("dds.udp") for n in _thread_names(driver.pid)):
        time.sleep(0.2)
    names = _thread_names(driver.pid)
    assert any(n.startswith("dds.udp") for n in names) and not any(n.startswith("dds.shm") for n in names), names
    count, threads = subscribe(life_s=30, enough=200)
    assert any(n.startswith("dds.shm") for n in threads), threads   # the subscriber did keep shared memory
    assert count >= 200
    assert driver.stop() == 0


def test_subscribers_joining_do_not_stall_the_realtime_driver(tmp_path):
    """Twelve subscribers (rmw's LOCALHOST transports: shared memory on) join the realtime driver one after another:
    its loop never stops for the shared-memory health check's 333 ms: the driver's own longest stall over the joins
    (`missed_periods_in_a_row`, its statistics reset just before) stays under 200 periods (200 ms). With every
    participant of ours on shared memory one stall skipped 151-344 periods in 4 of 9 such runs here, and an
    observer's gap was 333-335 ms in 3 of 8 rounds of bench/bench_transport.py. (An observer's gap is not the check:
    in one CI run this process's probe went 219 ms without a state while the driver skipped no period.)"""
    loop = RealtimeLoop(tmp_path / "loop", start_controller=False)
    try:
        assert loop.probe.wait_until(lambda: len(loop.states) > 500 and loop.bus(), 60), loop.logs()
        assert loop.bus()["dds_transport"] == UDPV4_LOCALHOST                    # the diagnostics say
        before = int(loop.bus()["skipped_periods"])
        loop.reset_statistics()
        t0 = loop.now_ns()
        counts = join(12)                           # plain rclpy: rmw's LOCALHOST transports, shared memory on
        t1 = loop.now_ns()
        bus = loop.fresh_bus(t1)
        arrival, _, _, _ = loop.window(t0, t1)
        gaps_ms = (arrival[1:] - arrival[:-1]) * 1e-6
    finally:
        codes = loop.stop()
    assert max(counts) > 0                           # the joiners did hear the driver
    # the stall is one block of ~333 ms (151-344 periods skipped); a loaded host adds many short ones (95 periods
    # in all over the 12 joiners in one CI run on UDPv4), so the longest stall is the check
    assert int(bus["missed_periods_in_a_row"]) < 200, (bus["missed_periods_in_a_row"], "skipped periods",
                                                        int(bus["skipped_periods"]) - before,
                                                        "observer's longest gaps, ms", sorted(gaps_ms)[-3:])
    assert codes[-1] == 0

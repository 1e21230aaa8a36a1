"""omx_control.ros.log.NodeLog: the same log record as rclpy's logger — console line, /rosout message, level — with
the caller's function, file and line (issue 11: rclpy's logger costs ~0.35 ms a line in the loop's thread; the cost
itself is bench/bench_logging.py's figure, not asserted here)."""
import json
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

SCRIPT = r'''
import json, sys, time
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.logging import LoggingSeverity
from rcl_interfaces.msg import Log
from omx_control.ros.log import DIRECT, NodeLog

rclpy.init()
node, listener = rclpy.create_node("log_source"), rclpy.create_node("log_listener")
records = []
listener.create_subscription(Log, "/rosout", lambda m: records.append(m) if m.name == "log_source" else None, 100)
exe = SingleThreadedExecutor()
exe.add_node(node)
exe.add_node(listener)
deadline = time.monotonic() + 10.0
while listener.count_publishers("/rosout") < 1 and time.monotonic() < deadline:
    exe.spin_once(timeout_sec=0.05)
log = NodeLog(node.get_logger())
if sys.argv[1] == "rclpy":
    log.direct = False                     # the fallback: rclpy's own logger

def refuse_goal():
    return [log.info("an info line"), log.warning("a warning line"), log.error("an error line")]

def quiet():
    node.get_logger().set_level(LoggingSeverity.ERROR)
    return [log.info("not shown"), log.warning("not shown either"), log.error("an error still")]

returns = refuse_goal() + quiet()
while len(records) < 4 and time.monotonic() < deadline:
    exe.spin_once(timeout_sec=0.05)
print(json.dumps({"direct": DIRECT, "returns": returns, "records": [
    {"level": int(m.level), "msg": m.msg, "function": m.function, "file": m.file, "line": int(m.line)}
    for m in records]}))
'''


def run(variant):
    env = dict(os.environ, PYTHONPATH=str(REPO),
               RCUTILS_CONSOLE_OUTPUT_FORMAT="[{severity}] [{name}] {function_name}:{line_number}: {message}")
    done = subprocess.run([sys.executable, "-c", SCRIPT, variant], capture_output=True, text=True, timeout=120,
                          cwd=REPO, env=env)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1]), done.stderr


def test_node_log_writes_rclpys_record_with_the_callers_function_and_line_and_honours_the_level():
    """Severities INFO 20, WARN 30, ERROR 40 (rcl_interfaces/Log); the logger at ERROR drops info and warning lines
    (their calls return False); every line logged reaches stderr and /rosout, naming the function that called
    info / warning / error and its line."""
    out, stderr = run("direct")
    assert out["direct"], "this rclpy (Jazzy 7.1.x) has rclpy_logging_rcutils_log: the fast path must be in use"
    assert out["returns"] == [True, True, True, False, False, True]
    lines = SCRIPT.splitlines()

    def line_of(text):                   # 1-based line of the statement of SCRIPT that starts with `text`
        return next(k for k, line in enumerate(lines, 1) if line.startswith(text))
    first, still = line_of('    return [log.info("an info line")'), line_of('    return [log.info("not shown")')
    expected = [(20, "an info line", "refuse_goal", first), (30, "a warning line", "refuse_goal", first),
                (40, "an error line", "refuse_goal", first), (40, "an error still", "quiet", still)]
    assert [(r["level"], r["msg"], r["function"], r["line"]) for r in out["records"]] == expected
    assert all(r["file"] == "<string>" for r in out["records"])
    for level, msg, function, line in expected:
        name = {20: "INFO", 30: "WARN", 40: "ERROR"}[level]
        assert f"[{name}] [log_source] {function}:{line}: {msg}" in stderr, stderr
    assert "not shown" not in stderr


def test_node_log_through_rclpys_logger_logs_every_severity_from_one_node_log():
    """The fallback for an rclpy without the direct call: rclpy's logger, one call site per severity (rclpy raises
    ValueError if one call site changes severity), the same messages, levels and level filter."""
    out, stderr = run("rclpy")
    assert out["returns"] == [True, True, True, False, False, True]
    assert [(r["level"], r["msg"]) for r in out["records"]] == [
        (20, "an info line"), (30, "a warning line"), (40, "an error line"), (40, "an error still")]
    assert "not shown" not in stderr

"""run.spin_resilient: one failing callback loses that callback, not the node."""

from __future__ import annotations

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor

from quad_mrp_control.ros.run import spin_resilient

pytestmark = pytest.mark.dds  # nodes or processes on a DDS domain


def test_a_failing_callback_is_counted_and_the_node_keeps_spinning(ros_context):
    node = rclpy.create_node("spin_resilient_test", context=ros_context)
    calls = []

    def tick():
        calls.append(len(calls))
        if len(calls) in (2, 3):
            raise RuntimeError("Unable to convert call argument '0' to Python object")
        if len(calls) >= 6:
            ros_context.try_shutdown()

    node.create_timer(0.001, tick)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    try:
        spin_resilient(ex, node)
    finally:
        ex.shutdown(timeout_sec=1.0)
        node.destroy_node()
    assert len(calls) == 6  # it went on after the two failures
    assert node.callback_errors == 2


HUNG_TEARDOWN = """
import sys, time
from rclpy.node import Node
from quad_mrp_control.ros.run import run_node

class Hung(Node):
    exit_code = 0

    def __init__(self):
        super().__init__("hung_teardown")
        self.create_timer(0.05, lambda: print("spinning", flush=True))

    def close(self):
        print("closed", flush=True)  # the node's own finishing runs before the deadline

    def destroy_node(self):
        time.sleep(600)  # the middleware hanging in its teardown

sys.exit(run_node(Hung, "hung_teardown", teardown_deadline=float(sys.argv[1])))
"""


def test_a_teardown_that_hangs_ends_the_process_after_its_deadline_saying_so(tmp_path):
    """Seen in CI under load: a reference_node that neither ended on SIGINT nor on SIGTERM
    3 s later, SIGKILLed by the launcher (exit -9, a failed run). After the spin the
    node's teardown has a deadline: past it the process exits with the node's exit code."""
    import signal
    import subprocess
    import sys
    import time

    from proc_helpers import clean_env, stop

    script = tmp_path / "hung.py"
    script.write_text(HUNG_TEARDOWN)
    p = subprocess.Popen([sys.executable, str(script), "1.0"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, env=clean_env())  # fmt: skip
    try:
        assert p.stdout.readline().strip() == "spinning"
        p.send_signal(signal.SIGINT)
        t0 = time.monotonic()
        out, err = p.communicate(timeout=30.0)
        took = time.monotonic() - t0
    finally:
        stop(p)
    assert p.returncode == 0, err
    assert "closed" in out
    assert "[WARN] [hung_teardown]: teardown did not end within 1 s" in err
    assert took < 20.0  # the deadline fired; the hung destroy_node would have slept 600 s

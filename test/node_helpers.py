"""Helpers of the in-process node tests: spin until a condition, collect messages."""

from __future__ import annotations

import time

from rclpy.executors import SingleThreadedExecutor


class Harness:
    """Nodes spun together in one executor of the test's context."""

    def __init__(self, ctx, *nodes):
        self.ctx = ctx
        self.ex = SingleThreadedExecutor(context=ctx)
        self.nodes = list(nodes)
        for n in nodes:
            self.ex.add_node(n)

    def add(self, node):
        self.nodes.append(node)
        self.ex.add_node(node)
        return node

    def spin_until(self, cond, timeout: float = 20.0) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if cond():
                return True
            self.ex.spin_once(timeout_sec=0.01)
        return cond()

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.01)

    def close(self):
        for n in self.nodes:
            self.ex.remove_node(n)
            n.destroy_node()
        self.ex.shutdown()

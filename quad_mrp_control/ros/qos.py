"""The history of the recorded per-step streams, defined once (no rclpy import).

The controller's per-step writers (``cmd_wrench``, ``cmd_rotor_thrusts`` and the ``~/``
debug topics) are reliable KEEP_LAST(:data:`STREAM_DEPTH`), and the recorder subscribes with
the same depth. sim_node's (``odom``, ``ground_truth/odom``, ``/clock``) keep 200: with this
depth there, a recorder stopped for 5 s in lockstep once held the loop up for 2.6 s (a
command stall, through DDS; not yet understood).

Why KEEP_LAST and not KEEP_ALL: a KEEP_ALL writer whose history is full blocks
``publish()`` (Fast DDS), so a stopped recorder would stall the controller and the
simulator. A KEEP_LAST writer never blocks; it overwrites the oldest sample a reader has
not acknowledged, so the history is what a stalled reader may fall behind by without a
loss. It is sized from a stall budget: :data:`STALL_BUDGET_S` wall seconds of a stopped
reader at :data:`STREAM_RATE_MAX_HZ` samples a second (a 500 Hz rig in real time, or a
100 Hz lockstep run at a real-time factor of 5). What a stall longer than that loses, the
recorder counts exactly from the writers' sequence numbers
(:class:`~quad_mrp_control.tools.recording.SegmentedBag`, ``missed``).

The cost is memory, only while samples are unacknowledged: the history holds what the
slowest reader has not acknowledged, at most the depth, about 0.75 kB a sample for an
Odometry and well under 0.2 kB for the rest; docs/nodes.md (the recorder) gives the
measured resident sizes.
"""

from __future__ import annotations

STALL_BUDGET_S = 10.0  # wall s a reader may stop without a sample lost
STREAM_RATE_MAX_HZ = 500.0  # samples per wall s of one per-step topic the budget is sized for
STREAM_DEPTH = int(STALL_BUDGET_S * STREAM_RATE_MAX_HZ)  # 5000: the history of every per-step writer

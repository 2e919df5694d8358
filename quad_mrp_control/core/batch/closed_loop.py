"""N vehicles in closed loop on one reference, without ROS: the engine of a campaign.

The batch law (:class:`~quad_mrp_control.core.batch.law.BatchController`, or with
``controller.law: se3`` the baseline, :mod:`.se3`) runs at
``simulation.control_rate`` on each vehicle's noisy measurement; the batch plant
(:class:`~quad_mrp_control.core.batch.dynamics.BatchQuadrotor`) integrates each with
RK4 at ``physics_rate`` holding its rotor commands. Every vehicle flies the configured
trajectory with the configured gains; what differs is its start, its disturbances, its
noise seed (:class:`BatchStart`) and, if given, its plant (``sim/plant.py``). No flips (the scalar closed loop,
:mod:`quad_mrp_control.core.sim.closed_loop`, flies them), and no Supervisor guard: the
law's commands go to the rotors as they are, which is what a campaign measures.
The measurements are the scalar loop's (:class:`~quad_mrp_control.core.sim.closed_loop.Mocap`:
``simulation.odom_rate`` and ``odom_latency``): the law runs on the newest one that has
arrived, else holds its command; until the first arrives the rotors hold their
initial thrust.

Frames: world ENU, body FLU (REP-103); ``R`` body → world, ``ω`` body.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from ..law.rotation import euler_zyx_to_rot, rotation_angle_many
from ..reference.trajectory import make_trajectory
from ..sim.closed_loop import Mocap
from .campaign import InitialCondition
from .dynamics import BatchQuadrotor
from .law import BatchReference
from .se3 import make_batch_controller


@dataclass(frozen=True)
class BatchStart:
    """The start of N vehicles: position (m) and velocity (m/s) world, attitude body →
    world, rate (rad/s) body, constant force (N, world) and torque (N m, body)
    disturbances, and the noise seed of each."""

    p: np.ndarray  # (N, 3)
    v: np.ndarray  # (N, 3)
    R: np.ndarray  # (N, 3, 3)
    w: np.ndarray  # (N, 3)
    force_disturbance: np.ndarray  # (N, 3)
    torque_disturbance: np.ndarray  # (N, 3)
    seeds: np.ndarray  # (N,)

    @property
    def n(self) -> int:
        return int(self.p.shape[0])


def start_of_configs(cfgs) -> BatchStart:
    """The starts the scalar closed loop takes from each config's ``simulation`` section
    (initial state, disturbances, seed): vehicle i is ``closed_loop.simulate(cfgs[i])``'s."""
    s = [c.simulation for c in cfgs]

    def rows(name):
        return np.array([getattr(x, name) for x in s], float)

    R = np.stack([euler_zyx_to_rot(*np.radians(x.initial_rpy_deg)) for x in s])
    return BatchStart(rows("initial_position"), rows("initial_velocity"), R, rows("initial_angular_velocity"),
                      rows("force_disturbance"), rows("torque_disturbance"),
                      np.array([x.seed for x in s], np.int64))  # fmt: skip


def start_of_campaign(cfg, ics: list[InitialCondition]) -> BatchStart:
    """Each run of a campaign on the configured trajectory: the reference at t = 0 displaced
    by the run's offset, its velocity, the attitude ``Rr(0) Rerr``, the run's rate and
    disturbances; the noise seed is the run's seed."""
    r0 = make_trajectory(cfg).sample(0.0)
    n = len(ics)
    return BatchStart(
        r0.position + np.array([ic.offset for ic in ics]),
        np.tile(r0.velocity, (n, 1)),
        np.einsum("ij,njk->nik", r0.rotation, np.array([ic.attitude_error for ic in ics])),
        np.array([ic.rate for ic in ics]),
        np.array([ic.force_disturbance for ic in ics]),
        np.array([ic.torque_disturbance for ic in ics]),
        np.array([ic.seed for ic in ics], np.int64),
    )


LOGGED = ("p", "p_err", "theta_err", "omega_err", "thrust", "torque", "rotors", "rotor_saturated", "jumps",
          "mrp_set", "att_err_angle")  # fmt: skip


def simulate_batch(
    cfg,
    start: BatchStart,
    duration: float | None = None,
    physics_rate: float | None = None,
    fields: tuple = LOGGED,
    controllers=None,
    plants=None,
) -> dict:
    """Fly every vehicle of ``start`` for ``duration`` s (default ``simulation.duration``);
    the log as arrays with a leading time axis (K,) then the vehicle axis: ``t`` (K,),
    ``p`` true position, ``p_err`` (true position - reference), ``theta_err`` ϑ̃,
    ``omega_err`` ω̃, ``thrust``, ``torque``, ``rotors``, ``rotor_saturated``, ``jumps``,
    ``mrp_set``, ``att_err_angle`` (rad, the angle of ``Rdᵀ R`` on the true attitude, as
    the scalar closed loop logs it). ``physics_rate`` (Hz) overrides the config's RK4 rate (see the batch
    dynamics for its accuracy); with ``simulation.odom_rate`` > 0 the measurements fall on
    its ticks. ``controllers``: a ``controller`` section per vehicle, differing from the
    config's in the gains and levels alone (``core/batch/law.PER_VEHICLE_KEYS``; a gain
    search flies its candidates in one batch). ``plants``: a
    :class:`~quad_mrp_control.core.sim.plant.Plant` per vehicle (default: the config's,
    ``Plant.of(cfg)``, for all): the vehicles each flies, whatever the law's model."""
    s = cfg.simulation
    duration = s.duration if duration is None else float(duration)
    dt = 1.0 / s.control_rate
    K, n = int(round(duration * s.control_rate)) + 1, start.n
    quad = BatchQuadrotor.from_config(cfg, n, seeds=start.seeds, physics_rate=physics_rate, plants=plants)
    quad.reset(start.p, start.v, R=start.R, w=start.w)
    quad.dp, quad.dth = np.array(start.force_disturbance, float), np.array(start.torque_disturbance, float)
    ctrl, traj = make_batch_controller(cfg, n, controllers), make_trajectory(cfg)  # controller.law's
    log = {"t": np.arange(K) * dt}
    mocap = Mocap(cfg, physics_rate)  # the scalar loop's measurements, on this plant's ticks
    taken: deque = deque()  # (stamp, measurement) not yet arrived
    rotors0 = quad.state.rotors.copy()  # held until the first measurement arrives
    held = None  # (row of the command, R_d, rotor command) in force
    for k in range(K):
        t = k * dt
        r = traj.sample(t)
        at, splits, rest = mocap.plan(k)
        if at is not None:
            taken.append((at, quad.measure()))
        x = quad.state
        arrived = None
        while taken and mocap.arrived(taken[0][0], t):
            arrived = taken.popleft()  # the newest that has arrived
        if arrived is not None:
            stamp, (p, v, R, w) = arrived
            rs = r if stamp == t else traj.sample(stamp)  # the reference at the measurement's stamp
            ref = BatchReference(*(np.broadcast_to(np.asarray(getattr(rs, f), float), (n, *np.shape(getattr(rs, f))))
                                   for f in BatchReference.__dataclass_fields__))  # fmt: skip
            cmd = ctrl.update(stamp, p, v, R, w, ref)
            held = ({"theta_err": cmd.theta_err, "omega_err": cmd.omega_err, "thrust": cmd.thrust,
                     "torque": cmd.torque, "rotors": cmd.rotor_thrusts, "rotor_saturated": cmd.rotor_saturated,
                     "jumps": cmd.jumps, "mrp_set": cmd.mrp_set}, cmd.R_d, cmd.rotor_thrusts)  # fmt: skip
        if held is None:  # nothing has arrived yet: the rotors hold their initial thrust
            z = np.zeros((n, 3))
            row = {"theta_err": z, "omega_err": z, "thrust": rotors0.sum(axis=1), "torque": z, "rotors": rotors0,
                   "rotor_saturated": np.zeros(n, bool), "jumps": np.zeros(n, int), "mrp_set": np.ones(n, int)}  # fmt: skip
            R_d = np.broadcast_to(np.eye(3), (n, 3, 3))  # none yet (the scalar log's identity)
            rotor_cmd = rotors0
        else:  # a new command, or the one held (no new measurement)
            row, R_d, rotor_cmd = dict(held[0]), held[1], held[2]
        row["p"], row["p_err"] = x.p, x.p - r.position
        if "att_err_angle" in fields:
            row["att_err_angle"] = rotation_angle_many(np.matmul(np.swapaxes(R_d, 1, 2), x.R))
        for name in fields:
            value = row[name]
            if k == 0:
                log[name] = np.zeros((K, *np.shape(value)), np.asarray(value).dtype)
            log[name][k] = value
        for h, stamp in splits:  # odom_rate: the measurements inside the step, at their ticks
            quad.step(h, rotor_cmd=rotor_cmd)
            taken.append((stamp, quad.measure()))
        quad.step(rest, rotor_cmd=rotor_cmd)
    return log

"""The vehicle the tuner's tests search on (test_tune.py, test_tune_interrupt.py)."""

from pathlib import Path

from quad_mrp_control.core import load_config

EXPERIMENT = load_config(Path(__file__).resolve().parents[1] / "config" / "paper_experiment.yaml")

# the paper's vehicle with roomier actuators, and a start that certifies under the sound
# readings, the allocation of the wrench included (Table 1's torques (60) need 24 N of thrust
# that 20 N of rotors cannot give): seed 5's first generation has a certified candidate
ROOMY = EXPERIMENT.with_(
    vehicle={
        "torque_max": [1.0, 1.1, 1.5],
        "yaw_coefficients": [0.3] * 4,
        "rotor_thrust_max": [5.0] * 4,
        "thrust_max": 18.0,
    },  # fmt: skip
    simulation={"duration": 4.0},
    controller={
        "law": "mrp",
        "attitude_integral": "mrp",
        "c_eps": 0.5,
        "lambda_ddot": "complete",
        "iota": "sound",
        "k_p": 0.4,
        "k_v": 3.0,
        "k_zeta": 0.3,
        "M_p": 1.2,
        "M_v": 2.5,
        "M_zeta": 0.5,
        "k_theta": [5.16, 6.68, 5.43],
        "k_omega": [0.043, 0.0557, 0.0678],
        "M_theta": [0.055, 0.065, 0.024],
        "M_omega": [0.011, 0.013, 0.008],
        "M_eps": [0.01925, 0.02275, 0.02],
    },  # fmt: skip
)

"""Pure-numpy core of quad_mrp_control (no ROS import).

Frames: world ENU (z up, gravity -g e3), body FLU (REP-103); R is body→world.
"""

from .allocation import Allocation
from .certifier import Certificate, Condition, certify, lemma5_constants
from .controller import Command, InputError, TrackingController, VehicleState
from .config import Config, ConfigError, config_from_dict, load_config
from .hybrid_mrp import HybridMRP
from .saturation import FAMILIES, Saturation
from .trajectory import Envelope, Reference, make_trajectory, certified_envelope

__all__ = [
    "Command", "InputError", "TrackingController", "VehicleState",
    "Allocation", "Certificate", "Condition", "certify", "lemma5_constants",
    "Config", "ConfigError", "config_from_dict", "load_config", "HybridMRP",
    "FAMILIES", "Saturation", "Envelope", "Reference", "make_trajectory",
    "certified_envelope",
]

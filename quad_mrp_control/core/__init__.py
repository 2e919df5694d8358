"""Pure-numpy core of quad_mrp_control (no ROS import).

Frames: world ENU (z up, gravity -g e3), body FLU (REP-103); R is body→world.
"""

from .config import Config, ConfigError, config_from_dict, load_config
from .law.allocation import Allocation
from .law.certifier import Certificate, Condition, certify, lemma5_constants
from .law.controller import Command, InputError, TrackingController, VehicleState
from .law.hybrid_mrp import HybridMRP
from .law.saturation import FAMILIES, Saturation
from .reference.trajectory import Envelope, Reference, certified_envelope, make_trajectory

__all__ = [
    "Command",
    "InputError",
    "TrackingController",
    "VehicleState",
    "Allocation",
    "Certificate",
    "Condition",
    "certify",
    "lemma5_constants",
    "Config",
    "ConfigError",
    "config_from_dict",
    "load_config",
    "HybridMRP",
    "FAMILIES",
    "Saturation",
    "Envelope",
    "Reference",
    "make_trajectory",
    "certified_envelope",
]

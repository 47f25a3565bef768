"""Physics of the cylindrical dielectric elastomer actuator (Li et al. 2021).

numpy and scipy only; this package knows nothing of hardware. The public API::

    from labrig.models import load_actuator, FullModel, published_cubic, expand_cubic
    from labrig.models import equilibrium, small_signal, elm_paper, elm

    params = load_actuator("configs/actuators/li2021.toml")
    full = FullModel(params)
    small_signal(full, dc_V=2150).frequency_hz      # 242.00 Hz
"""

from labrig.models.cubic import CubicModel, expand_cubic, published_cubic
from labrig.models.errors import (
    ConfigError,
    LinearisationError,
    ModelError,
    NoConvergenceError,
    StretchLimitError,
)
from labrig.models.full import FullModel
from labrig.models.parameters import ActuatorParams, load_actuator, preset_path
from labrig.models.protocol import ActuatorModel
from labrig.models.resonance import Resonance, elm, elm_paper, small_signal
from labrig.models.statics import Equilibrium, all_equilibria, equilibrium, max_dc_for_field

__all__ = [
    "ActuatorModel",
    "ActuatorParams",
    "ConfigError",
    "CubicModel",
    "Equilibrium",
    "FullModel",
    "LinearisationError",
    "ModelError",
    "NoConvergenceError",
    "Resonance",
    "StretchLimitError",
    "all_equilibria",
    "elm",
    "elm_paper",
    "equilibrium",
    "expand_cubic",
    "load_actuator",
    "max_dc_for_field",
    "preset_path",
    "published_cubic",
    "small_signal",
]

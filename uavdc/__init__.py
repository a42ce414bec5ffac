"""uavdc: UAV-enabled data collection via rainbow learning.

The model (:mod:`uavdc.config`, :mod:`uavdc.geometry`, :mod:`uavdc.channel`,
:mod:`uavdc.beamforming`, :mod:`uavdc.metrics`), the Gymnasium environment
(:mod:`uavdc.env`, registered as ``uavdc/DataCollection-v0``, and its vectorised form
:mod:`uavdc.vec_env`, the id's ``vector_entry_point``), the agents
(:mod:`uavdc.agents`) and their training (:mod:`uavdc.training`). Knows nothing of sweeps.
"""

import gymnasium as _gym

from .config import PRESETS, AgentConfig, Preset, Scenario, get_preset
from .env import DataCollectionEnv

__version__ = "0.1.0"
__all__ = ["Scenario", "AgentConfig", "Preset", "PRESETS", "get_preset", "DataCollectionEnv", "ENV_ID"]

ENV_ID = "uavdc/DataCollection-v0"
if ENV_ID not in _gym.registry:
    _gym.register(id=ENV_ID, entry_point="uavdc.env:DataCollectionEnv",
                  vector_entry_point="uavdc.vec_env:VecDataCollectionEnv")

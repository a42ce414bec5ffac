"""uavdc: UAV-enabled data collection via rainbow learning (model, environment, agents)."""
__version__ = "0.1.0"

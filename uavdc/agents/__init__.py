"""Outer-loop learners: networks, replay buffers and the FDQN / DDQN agents."""

from .base import BranchingAgent
from .ddqn import DDQNAgent
from .fdqn import FDQNAgent
from .networks import BranchingQNetwork, NoisyLinear
from .optim import FusedAdam
from .replay import PrioritizedReplay, ReplaySamples, SumTree, UniformReplay

__all__ = [
    "BranchingAgent", "FDQNAgent", "DDQNAgent", "BranchingQNetwork", "NoisyLinear", "FusedAdam",
    "SumTree", "ReplaySamples", "PrioritizedReplay", "UniformReplay",
]

"""The outer-loop learner: the stacked Q-network, replay and the FDQN / DDQN agent over S seeds."""

from .networks import StackedQNetwork
from .replay import ReplaySamples, StackedReplay, StackedSumTree
from .stacked import LEARNER_KINDS, Learner, StackedAgent

__all__ = ["StackedAgent", "Learner", "LEARNER_KINDS", "StackedQNetwork", "StackedReplay", "StackedSumTree",
           "ReplaySamples"]

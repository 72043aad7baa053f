"""Initiation-set learners (plain torch; no Stable-Baselines3 needed).

Modules:
    ivf: :class:`IVF`, the Initiation Value Function learned by TD(0) (paper Sec. 3.1).
    classifiers: :class:`InitiationClassifier`, binary and Equation-1 weighted (Sec. 3.2).
    optimism: :class:`CountBonus`, :class:`Optimism` (Sec. 3.3, Table 2).
    decision: :class:`InitiationDecision`, thresholds and gestation.
    learner: :class:`InitiationLearner`, the composed object Algorithm 1 drives.
    networks: the small MLP/CNN encoders.
    toy_envs: tiny options domains with exact answers (slippery chain, point mass).
"""

from sb3_initsets.learners.classifiers import (
    InitiationClassifier,
    class_balance,
    equation1_weights,
    weighted_bce,
)
from sb3_initsets.learners.decision import InitiationDecision
from sb3_initsets.learners.ivf import IVF
from sb3_initsets.learners.learner import METHODS, InitiationLearner
from sb3_initsets.learners.optimism import OPTIMISM_SCALES, CountBonus, Optimism, default_key

__all__ = [
    "IVF",
    "InitiationClassifier",
    "equation1_weights",
    "class_balance",
    "weighted_bce",
    "CountBonus",
    "Optimism",
    "OPTIMISM_SCALES",
    "default_key",
    "InitiationDecision",
    "InitiationLearner",
    "METHODS",
]

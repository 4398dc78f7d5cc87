"""Actuator sizing, the dual of the payload problem: for a task and a payload, the smallest
torques the motors need, with the optimal motion and its verification.

- :func:`size_uniform` (:mod:`loadcap.sizing.uniform`): the smallest scale of the rated
  torques (:mod:`loadcap.sizing.scaling` says what a scale multiplies), by a safeguarded
  root search on the largest payload, one :func:`loadcap.solve` per evaluation;
- :func:`size_joints` (:mod:`loadcap.sizing.peak`): per-joint peak torques ``T_i``
  minimising ``sum w_i T_i`` with ``|tau_i(t)| <= T_i`` over the motion, by a successive
  LP of its own over the trajectory and ``T``.

``loadcap size TASK --payload 10`` runs the first and, with ``--per-joint``, the second
from its motion.
"""

from __future__ import annotations

from .peak import JointSizing, size_joints
from .scaling import SCALED_TERMS, holding_scale, scaled_actuators, scaled_task, speed_only_use
from .uniform import UniformSizing, size_uniform

__all__ = [
    "SCALED_TERMS",
    "JointSizing",
    "UniformSizing",
    "holding_scale",
    "scaled_actuators",
    "scaled_task",
    "size_joints",
    "size_uniform",
    "speed_only_use",
]

"""Variable layout of one collocation node.

States ``x`` (``N_STATES`` = 250) and controls ``u`` (``N_CONTROLS`` = 102) of one node::

    x = [ q (33) | qdot (33) | s (92) | a (92) ]
    u = [ e (92) | m (10) ]

- ``q``: generalized coordinates in toolbox DOF order [rad or m]; ``qdot`` their rates.
- ``s``: muscle contraction states, s = l_CE cos(phi) / l_CE,opt [-], toolbox muscle order.
- ``a``: muscle activations [-].
- ``e``: neural excitations [-].
- ``m``: arm torque controls [-] (torque = ``ARM_TORQUE_SCALE`` * m), in DOF order of the
  torque-actuated (arm) DOFs.

The slices index the last axis, so ``x[..., Q]`` works for one node (250,) and for many
nodes (n, 250).
"""

from __future__ import annotations

from runmad_drake.constants import N_ARM_TORQUES, N_CONTROLS, N_DOF, N_MUSCLES, N_STATES

__all__ = [
    "A",
    "A_OFFSET",
    "E",
    "E_OFFSET",
    "I_ROT",
    "I_TX",
    "I_TY",
    "I_TZ",
    "M",
    "M_OFFSET",
    "N_ARM_TORQUES",
    "N_CONTROLS",
    "N_DOF",
    "N_MUSCLES",
    "N_STATES",
    "Q",
    "QDOT",
    "QDOT_OFFSET",
    "Q_OFFSET",
    "S",
    "S_OFFSET",
]

#: Offset of q in x.
Q_OFFSET = 0
#: Offset of qdot in x.
QDOT_OFFSET = Q_OFFSET + N_DOF
#: Offset of s in x.
S_OFFSET = QDOT_OFFSET + N_DOF
#: Offset of a in x.
A_OFFSET = S_OFFSET + N_MUSCLES
#: Offset of e in u.
E_OFFSET = 0
#: Offset of m in u.
M_OFFSET = E_OFFSET + N_MUSCLES

#: Slice of q (33) in x.
Q = slice(Q_OFFSET, Q_OFFSET + N_DOF)
#: Slice of qdot (33) in x.
QDOT = slice(QDOT_OFFSET, QDOT_OFFSET + N_DOF)
#: Slice of s (92) in x.
S = slice(S_OFFSET, S_OFFSET + N_MUSCLES)
#: Slice of a (92) in x.
A = slice(A_OFFSET, A_OFFSET + N_MUSCLES)
#: Slice of e (92) in u.
E = slice(E_OFFSET, E_OFFSET + N_MUSCLES)
#: Slice of m (10) in u.
M = slice(M_OFFSET, M_OFFSET + N_ARM_TORQUES)

#: Indices in q of the pelvis rotation (heading about the vertical) and translations
#: (toolbox DOF order: rotation, obliquity, tilt, tx, ty, tz; ``tests/unit/test_model.py``).
I_ROT, I_TX, I_TY, I_TZ = 0, 3, 4, 5

assert A.stop == N_STATES, "state layout does not add up to N_STATES"
assert M.stop == N_CONTROLS, "control layout does not add up to N_CONTROLS"

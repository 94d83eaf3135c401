"""Inverse dynamics of the runMaD plant with ground contact as a CasADi expression graph.

:class:`SymbolicMultibody` rebuilds, from Drake's float ``MultibodyPlant``, the recursive
Newton–Euler inverse dynamics of the *full* plant (37 coordinates: the 33 DOFs plus the
four knee translations) with gravity and the 16 contact forces
(:mod:`runmad_drake.dynamics.contact`, the same formulas, evaluated on CasADi symbols), and
lets CasADi differentiate it. Evaluating the value and the exact Jacobians of all nodes in
one call replaces the per-node Drake ``AutoDiffXd`` passes of
:meth:`~runmad_drake.dynamics.residual.RunmadDynamics.multibody_ad_batch`, which are most of
the evaluation time (docs/performance.md).

Conventions (Drake's, all SI): world frame W, y up; for a joint with inboard frame F (fixed
on the parent body P) and outboard frame M (fixed on the child body B) a revolute joint
rotates M about the unit axis ``â`` (expressed in F, equal in M) by ``q`` [rad], a prismatic
joint translates M along ``â`` by ``q`` [m]; ``v = q̇`` for both. Welds are rigid. Each
body has a spatial inertia (mass [kg], centre of mass in B [m], rotational inertia about
the centre of mass [kg m²]).

Newton–Euler here works in the world frame: a forward pass gives every body's pose,
angular velocity and acceleration, origin velocity and acceleration; each body needs the
force ``f = m (a_c − g) − Σ F_Q`` and the moment about the world origin
``n = I_c α + ω × I_c ω + p_c × m (a_c − g) − Σ p_Q × F_Q`` (``p_c``, ``a_c``: its centre of
mass position and acceleration; ``F_Q`` the contact forces at its points ``p_Q``, all in
W); a backward pass sums them over each
joint's outboard subtree, and the joint's generalized force is ``â_W · (n_sub − p_M × f_sub)``
(revolute, moment about a point on the axis) or ``â_W · f_sub`` (prismatic). The contact
forces are applied at the contact points themselves.

The test suite checks the values and the Jacobians against Drake's ``CalcInverseDynamics``
and its ``AutoDiffXd`` plant at random states (``tests/unit/test_multibody.py``).

The functions are compiled to machine code once per model (C code from CasADi's code
generator, built with the system C compiler and cached under
:func:`cache_directory`); without a compiler they run in CasADi's virtual machine, which
gives the same numbers, more slowly. CasADi is imported only here, when the class is
constructed.
"""

from __future__ import annotations

import hashlib
import logging
import os
import shutil
import subprocess
import tempfile
import warnings
from pathlib import Path

import numpy as np

from runmad_drake.dynamics import contact as contact_model

__all__ = ["SymbolicMultibody", "cache_directory", "TreeJoint"]

#: Bump when the generated expressions change (part of the compiled library's cache key).
_FORMAT_VERSION = 1
#: C compiler optimisation of the generated code: ``-O1`` compiles in ≈ 20 s (4.7 MB of
#: straight-line C, ≈ 193 000 operations for the value and Jacobians of one node); ``-O2``
#: had not finished after 2 min and 2 GB of compiler memory.
COMPILER_FLAGS = ("-O1",)


def cache_directory() -> Path:
    """Folder of the compiled multibody libraries: ``$RUNMAD_DRAKE_CACHE`` or
    ``$XDG_CACHE_HOME/runmad_drake`` (default ``~/.cache/runmad_drake``)."""
    env = os.environ.get("RUNMAD_DRAKE_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "runmad_drake"


class TreeJoint:
    """One joint of the plant's tree, as read from Drake (float data only).

    Attributes:
        kind: ``"revolute"``, ``"prismatic"`` or ``"weld"``.
        parent, child: body indices (into the plant's bodies; 0 = world).
        coordinate: position index of the joint's coordinate (``None`` for a weld).
        axis: unit axis ``â`` in F ``(3,)`` (zeros for a weld).
        R_PF, p_PF: rotation ``(3, 3)`` and position ``(3,)`` [m] of F in P.
        R_BM, p_BM: rotation and position [m] of M in the child body B.
    """

    def __init__(self, joint) -> None:
        kind = joint.type_name()
        if kind not in ("revolute", "prismatic", "weld"):
            raise ValueError(f"joint {joint.name()}: type {kind!r} is not supported")
        self.name = joint.name()
        self.kind = kind
        self.parent = int(joint.parent_body().index())
        self.child = int(joint.child_body().index())
        self.coordinate = int(joint.position_start()) if kind != "weld" else None
        if kind == "revolute":
            self.axis = np.asarray(joint.revolute_axis(), float)
        elif kind == "prismatic":
            self.axis = np.asarray(joint.translation_axis(), float)
        else:
            self.axis = np.zeros(3)
        X_PF = joint.frame_on_parent().GetFixedPoseInBodyFrame()
        X_BM = joint.frame_on_child().GetFixedPoseInBodyFrame()
        self.R_PF, self.p_PF = X_PF.rotation().matrix(), X_PF.translation().copy()
        self.R_BM, self.p_BM = X_BM.rotation().matrix(), X_BM.translation().copy()


def _tree(plant) -> tuple[list[TreeJoint], dict[int, tuple[float, np.ndarray, np.ndarray]]]:
    """Joints in an order where every parent body comes before its children, and the
    spatial inertia of every body: ``{body index: (mass [kg], p_BBcm (3,) [m], I_Bcm (3, 3)
    [kg m²] about the centre of mass, in B)}``."""
    from pydrake.multibody.tree import BodyIndex, JointIndex

    context = plant.CreateDefaultContext()
    joints = [TreeJoint(plant.get_joint(JointIndex(i))) for i in range(plant.num_joints())]
    by_child = {j.child: j for j in joints}
    if len(by_child) != len(joints):
        raise ValueError("a body has two inboard joints: the plant is not a tree")
    ordered, placed = [], {0}
    while len(ordered) < len(joints):
        ready = [j for j in joints if j.parent in placed and j.child not in placed]
        if not ready:
            raise ValueError("the plant's joints do not form a tree rooted at the world")
        for j in ready:
            ordered.append(j)
            placed.add(j.child)
    inertia = {}
    for b in range(1, plant.num_bodies()):
        body = plant.get_body(BodyIndex(b))
        M = body.CalcSpatialInertiaInBodyFrame(context)
        mass = float(M.get_mass())
        com = np.asarray(M.get_com(), float)
        I_Bo = M.CalcRotationalInertia().CopyToFullMatrix3()
        # shift the rotational inertia from B's origin to the centre of mass
        I_cm = I_Bo - mass * (float(com @ com) * np.eye(3) - np.outer(com, com))
        inertia[b] = (mass, com, I_cm)
    return ordered, inertia


def _rotation(axis: np.ndarray, angle):
    """CasADi rotation matrix about the constant unit ``axis`` by ``angle`` (Rodrigues)."""
    import casadi as ca

    k = ca.DM(axis.reshape(3, 1))
    K = ca.skew(k)
    return ca.DM.eye(3) + ca.sin(angle) * K + (1 - ca.cos(angle)) * ca.mtimes(K, K)


class SymbolicMultibody:
    """Inverse dynamics with gravity and ground contact of a Drake plant, in CasADi.

    Args:
        plant: a finalized float ``MultibodyPlant`` whose joints are revolute, prismatic
            or welds (``q̇ = v``), with uniform gravity as its only force element.
        contact_points: ``(bodies, positions)``: the body index of each contact point and
            its position in that body's frame ``(n_c, 3)`` [m].
        compile: build the functions to machine code (cached); ``False`` uses CasADi's
            virtual machine.

    Attributes:
        nq: number of plant coordinates (37 for runMaD).
        n_contacts: number of contact points.
        compiled: whether the functions run as compiled code.
    """

    def __init__(self, plant, contact_points, compile: bool = True) -> None:
        import casadi as ca

        joints, inertia = _tree(plant)
        if plant.num_force_elements() != 1:
            raise ValueError("the plant must have gravity as its only force element")
        self.nq = plant.num_positions()
        if plant.num_velocities() != self.nq:
            raise ValueError("the plant must have q̇ = v")
        bodies, positions = contact_points
        self.n_contacts = len(bodies)
        gravity = np.asarray(plant.gravity_field().gravity_vector(), float)

        nq = self.nq
        q = ca.SX.sym("q", nq)
        v = ca.SX.sym("v", nq)
        a = ca.SX.sym("a", nq)
        zero = ca.SX.zeros(3, 1)
        R = {0: ca.SX.eye(3)}
        p = {0: zero}
        w = {0: zero}
        vo = {0: zero}
        al = {0: zero}
        ao = {0: zero}
        point_of_joint = {}
        for j in joints:
            P, B = j.parent, j.child
            R_WF = ca.mtimes(R[P], ca.DM(j.R_PF))
            p_F = p[P] + ca.mtimes(R[P], ca.DM(j.p_PF))
            axis_W = ca.mtimes(R_WF, ca.DM(j.axis))
            w_B, al_B = w[P], al[P]
            if j.kind == "revolute":
                i = j.coordinate
                R_WM = ca.mtimes(R_WF, _rotation(j.axis, q[i]))
                p_M = p_F
                w_B = w[P] + axis_W * v[i]
                al_B = al[P] + axis_W * a[i] + ca.cross(w[P], axis_W * v[i])
            elif j.kind == "prismatic":
                i = j.coordinate
                R_WM = R_WF
                p_M = p_F + axis_W * q[i]
            else:
                R_WM = R_WF
                p_M = p_F
            r = p_M - p[P]
            v_M = vo[P] + ca.cross(w[P], r)
            a_M = ao[P] + ca.cross(al[P], r) + ca.cross(w[P], ca.cross(w[P], r))
            if j.kind == "prismatic":
                i = j.coordinate
                v_M = v_M + axis_W * v[i]
                a_M = a_M + axis_W * a[i] + 2 * ca.cross(w[P], axis_W * v[i])
            # B in M: X_MB = X_BM^-1
            R_MB = j.R_BM.T
            p_MB = -R_MB @ j.p_BM
            R[B] = ca.mtimes(R_WM, ca.DM(R_MB))
            rb = ca.mtimes(R_WM, ca.DM(p_MB))
            p[B] = p_M + rb
            w[B], al[B] = w_B, al_B
            vo[B] = v_M + ca.cross(w_B, rb)
            ao[B] = a_M + ca.cross(al_B, rb) + ca.cross(w_B, ca.cross(w_B, rb))
            point_of_joint[j.name] = (p_M, axis_W)

        # contact points: world positions and velocities, forces (the package's formulas)
        pts = [p[int(b)] + ca.mtimes(R[int(b)], ca.DM(np.asarray(o, float))) for b, o in
               zip(bodies, positions, strict=True)]  # fmt: skip
        vel = [vo[int(b)] + ca.cross(w[int(b)], pts[k] - p[int(b)]) for k, b in enumerate(bodies)]
        P_obj = np.array([[pt[c] for c in range(3)] for pt in pts], dtype=object)
        V_obj = np.array([[vl[c] for c in range(3)] for vl in vel], dtype=object)
        F_obj = contact_model.contact_forces(P_obj, V_obj)
        forces = [ca.vertcat(*F_obj[k]) for k in range(self.n_contacts)]

        # body loads about the world origin
        g = ca.DM(gravity.reshape(3, 1))
        wrench = {}
        for b, (mass, com, I_cm) in inertia.items():
            p_c = p[b] + ca.mtimes(R[b], ca.DM(com))
            rc = p_c - p[b]
            a_c = ao[b] + ca.cross(al[b], rc) + ca.cross(w[b], ca.cross(w[b], rc))
            I_W = ca.mtimes([R[b], ca.DM(I_cm), R[b].T])
            f = mass * (a_c - g)
            n = ca.mtimes(I_W, al[b]) + ca.cross(w[b], ca.mtimes(I_W, w[b])) + ca.cross(p_c, f)
            wrench[b] = [f, n]
        for k, b in enumerate(bodies):
            wrench[int(b)][0] = wrench[int(b)][0] - forces[k]
            wrench[int(b)][1] = wrench[int(b)][1] - ca.cross(pts[k], forces[k])
        tau = [ca.SX(0)] * nq
        for j in reversed(joints):
            f_sub, n_sub = wrench[j.child]
            if j.kind != "weld":
                p_M, axis_W = point_of_joint[j.name]
                if j.kind == "revolute":
                    tau[j.coordinate] = ca.dot(axis_W, n_sub - ca.cross(p_M, f_sub))
                else:
                    tau[j.coordinate] = ca.dot(axis_W, f_sub)
            if j.parent != 0:
                wrench[j.parent][0] = wrench[j.parent][0] + f_sub
                wrench[j.parent][1] = wrench[j.parent][1] + n_sub
        tau = ca.vertcat(*tau)
        F = ca.vertcat(*forces)  # (3 n_c,) point by point [Fx, Fy, Fz]
        qv = ca.vertcat(q, v)
        J_tau = ca.jacobian(tau, qv)
        J_F = ca.jacobian(F, qv)
        M = ca.jacobian(tau, a)
        self._values = ca.Function("runmad_id", [q, v, a], [tau, F])
        self._derivatives = ca.Function(
            "runmad_id_jac",
            [q, v, a],
            [tau, ca.densify(J_tau), ca.densify(M), F, ca.densify(J_F)],
        )
        self.compiled = False
        if compile:
            self._compile()
        self._maps: dict[tuple[str, int], object] = {}

    # ------------------------------------------------------------------ compilation
    def _compile(self) -> None:
        """Replace the functions by compiled ones (cached library), if a C compiler is
        available and the cache folder writable; otherwise keep the virtual machine (same
        numbers, ≈ 10x slower) and say why in a warning."""
        import casadi as ca

        cc = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
        if cc is None:
            warnings.warn(
                "no C compiler (cc/gcc, or $CC) found: the multibody rows run in CasADi's "
                "virtual machine (slower); install gcc for the compiled path",
                RuntimeWarning,
                stacklevel=3,
            )
            return
        source_key = hashlib.sha256()
        source_key.update(str(_FORMAT_VERSION).encode())
        source_key.update(ca.__version__.encode())
        source_key.update(" ".join((cc, *COMPILER_FLAGS)).encode())
        for fun in (self._values, self._derivatives):
            source_key.update(fun.serialize().encode())
        lib = cache_directory() / f"runmad_id_{source_key.hexdigest()[:16]}.so"
        try:
            if not lib.exists():
                logging.getLogger(__name__).info(
                    "compiling the model's dynamics (once per machine, about 30 s) into %s",
                    lib.parent,
                )
                self._build_library(cc, lib)
        except (OSError, subprocess.CalledProcessError) as exc:
            detail = getattr(exc, "stderr", None) or exc
            warnings.warn(
                f"could not build the compiled multibody library {lib} ({detail}); the "
                "multibody rows run in CasADi's virtual machine (slower). Set "
                "RUNMAD_DRAKE_CACHE to a writable folder to fix this.",
                RuntimeWarning,
                stacklevel=3,
            )
            return
        self._values = ca.external("runmad_id", str(lib))
        self._derivatives = ca.external("runmad_id_jac", str(lib))
        self.compiled = True

    def _build_library(self, cc: str, lib: Path) -> None:
        """Generate the C code of both functions and compile it to ``lib`` (written under
        a temporary name and renamed: a half-written library is never loaded, and two
        processes building at once both end with a complete file)."""
        import casadi as ca

        lib.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=lib.parent) as tmp:
            gen = ca.CodeGenerator("runmad_id.c", {"with_header": False})
            gen.add(self._values)
            gen.add(self._derivatives)
            c_file = gen.generate(tmp + os.sep)
            so_tmp = os.path.join(tmp, "lib.so")
            cmd = [cc, *COMPILER_FLAGS, "-fPIC", "-shared", c_file, "-o", so_tmp, "-lm"]
            subprocess.run(cmd, check=True, capture_output=True, text=True)
            os.replace(so_tmp, lib)

    def _mapped(self, which: str, n: int):
        """``(buffer, evaluate)`` of the function mapped over ``n`` nodes (cached): CasADi
        reads the inputs from and writes the outputs into numpy memory directly
        (converting DM outputs to numpy cost 3x the evaluation itself)."""
        key = (which, n)
        entry = self._maps.get(key)
        if entry is None:
            base = self._values if which == "values" else self._derivatives
            entry = base.map(n).buffer()
            self._maps[key] = entry
        return entry

    def _call(self, which: str, q: np.ndarray, v: np.ndarray, a: np.ndarray, shapes):
        """Evaluate for a batch; ``shapes``: per output, its per-node shape in CasADi's
        column-major order ``(columns, rows)``. Returns fresh arrays ``(n, columns,
        rows)``."""
        n = q.shape[0]
        if q.shape != (n, self.nq) or v.shape != q.shape or a.shape != q.shape:
            raise ValueError(
                f"q, v, a must have shape (n, {self.nq}); got {q.shape}, {v.shape}, {a.shape}"
            )
        buf, evaluate = self._mapped(which, n)
        args = [np.ascontiguousarray(x, dtype=np.float64) for x in (q, v, a)]
        outs = [np.empty((n, *shape)) for shape in shapes]
        for i, x in enumerate(args):
            buf.set_arg(i, memoryview(x.reshape(-1)))
        for i, x in enumerate(outs):
            buf.set_res(i, memoryview(x.reshape(-1)))
        evaluate()
        return outs

    # ------------------------------------------------------------------ evaluation
    def values(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Generalized forces and contact forces for a batch of full states.

        Args:
            q, v, a: ``(n, nq)`` plant positions [rad, m], velocities, accelerations.

        Returns:
            ``tau`` ``(n, nq)`` [N·m, N]: ``ID(q, v, a)`` with gravity and the contact
            forces applied (what ``CalcInverseDynamics`` returns with them as external
            forces), and the contact forces ``F`` ``(n, n_c, 3)`` [N], world frame.
        """
        nq, nc = self.nq, self.n_contacts
        tau, F = self._call("values", q, v, a, [(1, nq), (1, 3 * nc)])
        return tau[:, 0], F.reshape(-1, nc, 3)

    def derivatives(
        self, q: np.ndarray, v: np.ndarray, a: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Values and exact Jacobians for a batch of full states ``(n, nq)``.

        Returns:
            ``tau`` ``(n, nq)`` [N·m, N]; ``dtau/d[q, v]`` ``(n, nq, 2 nq)``; the mass
            matrix ``M = dtau/da`` ``(n, nq, nq)`` [kg, kg m, kg m²]; contact forces ``F``
            ``(n, n_c, 3)`` [N]; ``dF/d[q, v]`` ``(n, n_c, 3, 2 nq)``.
        """
        nq, nc = self.nq, self.n_contacts
        shapes = [(1, nq), (2 * nq, nq), (nq, nq), (1, 3 * nc), (2 * nq, 3 * nc)]
        tau, J, M, F, JF = self._call("derivatives", q, v, a, shapes)
        n = q.shape[0]
        return (
            tau[:, 0],
            J.transpose(0, 2, 1),
            M.transpose(0, 2, 1),
            F.reshape(n, nc, 3),
            JF.transpose(0, 2, 1).reshape(n, nc, 3, 2 * nq),
        )

"""Trajectory piecewise-linear (TPWL) reduced models of the trunk (Tonkens et al. 2021), as
the seed's appendix A.1 builds them. Privileged: it reads the simulator's full FE state.

Build (:func:`build`):

1. ``n_runs`` (5) Latin-hypercube input sequences in [0, u_max] (250 mN): knots every
   ``knot_dt`` seconds, each cable's knot values stratified over the range, the first
   knot 0 (the runs start from rest), joined by a monotone cubic; each run ``t_run`` s.
2. Snapshot matrix of the free DOFs' displacements x - x_ref (x_ref the first state, the
   rest state); POD basis U = its ``n_modes`` leading left singular vectors. Positions
   and velocities share U (Tonkens' V = I_2 (x) U), so the reduced state is
   r = (U^T (x - x_ref), U^T v), d = 2 ``n_modes`` (the paper's 28 = 2 x 14).
3. Linearisation points, by the roll-out rule: start at the first state; roll the reduced
   TPWL model (the points so far, nearest point) along each training run from its start;
   where the pointwise relative error of the reduced positions or velocities,
   ||r_hat - r|| / max(||r||, floor), passes ``threshold`` (10%) at the end of a step,
   add a point at the true state that step starts from and restart the roll-out there
   (the paper's criterion; Tonkens used velocity errors against an absolute 200).
   ``floor`` = ``floor_share`` of the largest norm over the training data keeps the error
   relative away from rest.
4. Refinement by the one-step error: the roll-out rule checks each step against the
   points that existed when the roll-out passed it, and against the last point added,
   while the model serves a step by the nearest point among all of them (a point added
   later, nearer in position but with another velocity and input, can take a step over).
   So, with the finished set and its own blending, take one step from every true state
   of the training runs; add a point at the start state of each step whose relative
   error (as in 3) passes ``threshold``; repeat until no step does (at most
   ``max_refine`` passes, 20). A step that starts at a point is served by that point,
   whose model reproduces the simulator's step there (see 5: within 2% on the trunk),
   so the passes end with every one-step error below the threshold (``info``
   ``refine_unfixable`` counts the failing steps that start at a point: 0). ``info`` keeps the points of the roll-out rule
   (``n_rollout_points``) and those each pass added (``refine_added``).
5. Local models at each point (x_i, v_i, u_i), Galerkin-projected on U, from the FE mass
   M, damping C, consistent tangent stiffness K (with the cables' stiffness at u_i),
   input matrix B (``Trunk.mass_matrix``, ``damping_matrix``, ``tangent_stiffness``,
   ``input_matrix``) and the stiffness K_step of the simulator's implicit step
   (``warped_stiffness``)::

       q_r' = v_r
       M_r v_r' = M_r f_i - K_r (q_r - q_r,i) + B_r (u - u_i) - C_r v_r,

   M_r = U^T M U, K_r = U^T K U, C_r = U^T C U - dt (K_r - U^T K_step U), B_r = U^T B.
   The output map is the tip of the full state, z = S_tip (x_ref + U q_r) - z_rest
   (exact, linear).

   The damping C - dt (K - K_step) makes each local model's backward-Euler step at the
   control period the linearisation of the simulator's own step (a linearised implicit
   Euler whose implicit part has the warped K_w, not K); with C alone the one-step
   velocity error is about 4% even at the linearisation point's neighbours.

   The constant term f_i makes the local model's step from its own point the
   simulator's step from (x_i, v_i, u_i), projected on U: v_r* = U^T S^-1 (M v_i + dt
   F_i), S = M + dt C + dt^2 K_step, solved on the full FE system once per point
   (:func:`_local_model`). The Galerkin constant M_r^-1 U^T F_i would instead give
   (U^T S U)^-1 U^T (M v_i + dt F_i): the trunk's step is nearly quasi-static (dt^2
   K_step dominates S), the Galerkin solve misses the stiff out-of-basis part of it, and
   the Galerkin models' one-step velocity error at their own linearisation points
   reached 35% (median 5%; the roll-out rule then added a point at nearly every other
   step, 491 in all), which no choice of points or blending removes. With f_i the error
   there is under 2% (median 0.6%). Replacing the Jacobians too by the projection of the
   full step (U^T S^-1 M U, ...) is no better at the neighbours and left 48 of 371 local
   models unstable (spectral radius up to 3.5); the Galerkin Jacobians keep every one
   stable (at most 0.979 on the shipped set).

Blending: nearest point (Tonkens' default), by the distance of the reduced positions
||q_r - q_r,i|| (their distance weights q 1, v 0). Measured on the trunk with the
roll-out rule's points alone (327): the best point of the set for each training step
has a one-step error under 10% everywhere (at most 9.5%), but the nearest in positions
passes 10% on 43 of the 1000 steps (max 68%); adding the velocities to the distance
(weights 0.01, 0.03, 0.1 s) makes that 36, 35, 53 steps with a max of 55% or more, so
the blending stays as it is and the refinement points close the gap (with them in the
set, those weights make 1, 10, 22 steps fail again). The floor is not the cause
either: with 2% or 10% of the largest norms instead of 5% the same points fail on 46 or
41 steps, and the steps that end near rest (velocity under its floor) are within 9%.
Roll-outs use backward Euler at dt, the discretisation of the MPC core, which plans
with the nearest point's model at each node of its reference (:class:`TPWLModel` is a
``PlanningModel``).

Command line (``assm-tpwl``)::

    python -m baselines.tpwl -o baselines/models/trunk_tpwl.npz
"""
from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.interpolate import PchipInterpolator

from controllers.cli import at_least, positive
from controllers.ssm import SSMFileError
from controllers.ssm.fileio import atomic_write_npz, read_npz, to_jsonable
from controllers.ssm.signals import latin_hypercube

KIND = "tpwl_model"
VERSION = 1
MODELS = Path(__file__).parent / "models"
DEFAULTS = dict(n_runs=5, t_run=2.0, u_max=250.0, knot_dt=0.3, n_modes=14, threshold=0.1,
                floor_share=0.05, seed=0, max_refine=20)


def _dense(a) -> np.ndarray:
    return a.toarray() if hasattr(a, "toarray") else np.asarray(a, float)


# -- the FE systems TPWL reduces ----------------------------------------------------------------
def _structure(fingerprint: str) -> tuple:
    """The mesh and formulation fields of a TrunkFE fingerprint (``mesh|E|nu|m|rayleigh|g|
    volumetric|lumping``), without the material ones."""
    f = fingerprint.split("|")
    return (f[0],) + tuple(f[5:]) if len(f) >= 8 else tuple(f)


class TrunkFE:
    """The trunk seen as TPWL needs it: free DOFs, their matrices at the current state.

    ``positions``/``velocities``: x, v over the free DOFs [mm, mm/s]; ``matrices(u)``:
    (M [kg], C [kg/s], K [mN/mm], K_step [mN/mm], B [mN/mN], F [mN]) at the current state
    and tensions u; K_step is the stiffness the simulator's implicit step uses (the trunk's
    linearised implicit Euler takes the warped K_w, without the geometric and cable terms).
    """

    def __init__(self, robot) -> None:
        self.robot = robot
        self.name, self.dt, self.n_u, self.n_w = robot.name, robot.dt, robot.n_u, robot.n_w
        self.u_low, self.u_high = robot.u_low, robot.u_high
        self.free = robot.free_dofs
        self.n_q = len(self.free)
        self.tip_rows = 3 * (robot.tip_node - robot.n_fixed) + np.arange(3)
        self.z_offset = robot.tip_position() - robot.tip()     # the rest tip [mm]
        p = robot.params
        self.fingerprint = f"{p['mesh']}|E{p['E']}|nu{p['nu']}|m{p['mass']}|{p['rayleigh']}|" \
                           f"g{p['gravity']}|{p['volumetric']}|{p['lumping']}"

    def reset(self) -> None:
        self.robot.reset()

    def step(self, u) -> None:
        self.robot.step(u)

    def positions(self) -> np.ndarray:
        return self.robot.x.ravel()[self.free]

    def velocities(self) -> np.ndarray:
        return self.robot.v.ravel()[self.free]

    def matrices(self, u):
        r, s = self.robot, self.robot.state
        return (r.mass_matrix(), r.damping_matrix(s), r.tangent_stiffness(s, u),
                r.warped_stiffness(s), r.input_matrix(s), r.force(s, u))


def lhs_inputs(n_steps: int, dt: float, u_max: float, knot_dt: float, n_u: int,
               rng: np.random.Generator) -> np.ndarray:
    """A Latin-hypercube input sequence (n_steps, n_u) in [0, u_max], from 0 (see step 1)."""
    n_knots = max(int(np.ceil(n_steps * dt / knot_dt)) + 1, 2)
    vals = 0.5 * (latin_hypercube(n_knots, n_u, rng) + 1.0) * u_max
    vals[0] = 0.0
    t = (np.arange(n_steps) + 0.5) * dt
    return np.clip(PchipInterpolator(np.arange(n_knots) * knot_dt, vals, axis=0)(t), 0.0, u_max)


# -- the model set ------------------------------------------------------------------------------
@dataclass
class TPWLModel:
    """A TPWL model set (see the module docstring).

    Attributes:
        robot, dt: robot name and control period [s].
        U (n_q, n_modes): POD basis of the free DOFs; x_ref (n_q,) its reference [mm].
        r_pts (P, d), u_pts (P, n_u): the linearisation points (reduced state, input).
        A (P, d, d), B (P, d, n_u), c (P, d): continuous local models dr/dt = A r + B u + c.
        H (n_w, d), g (n_w,): the tip z = H r + g [mm].
        train_r (n_runs, T + 1, d), train_u (n_runs, T, n_u): the reduced training runs
            (float32), for checking the one-step error.
        settings, info: build settings and figures (basis energy, build time, ...).
        fingerprint: the FE model the set was built on.
    """

    robot: str
    dt: float
    U: np.ndarray
    x_ref: np.ndarray
    r_pts: np.ndarray
    u_pts: np.ndarray
    A: np.ndarray
    B: np.ndarray
    c: np.ndarray
    H: np.ndarray
    g: np.ndarray
    train_r: np.ndarray
    train_u: np.ndarray
    fingerprint: str = ""
    settings: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)
    hash: str = ""

    variant = "tpwl"
    privileged = True
    n_history = 1

    @property
    def n_modes(self) -> int:
        return self.U.shape[1]

    @property
    def dim(self) -> int:
        return 2 * self.n_modes

    @property
    def n_u(self) -> int:
        return self.B.shape[2]

    @property
    def n_w(self) -> int:
        return self.H.shape[0]

    @property
    def n_points(self) -> int:
        return len(self.r_pts)

    def reduce(self, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        """r = (U^T (x - x_ref), U^T v) for free-DOF positions x and velocities v."""
        return np.concatenate([(np.asarray(x) - self.x_ref) @ self.U, np.asarray(v) @ self.U])

    def nearest(self, r: np.ndarray) -> np.ndarray:
        """Index of the nearest point (reduced positions) for each row of r (N, d)."""
        q = np.atleast_2d(r)[:, :self.n_modes]
        d2 = ((q[:, None, :] - self.r_pts[None, :, :self.n_modes]) ** 2).sum(-1)
        return np.argmin(d2, axis=1)

    def discrete(self, h: float):
        """Per-point backward-Euler steps (A_d, B_d, c_d) over h [s] (cached)."""
        cache = self.__dict__.setdefault("_steps", {})
        if h not in cache:
            cache[h] = _backward_euler(self.A, self.B, self.c, h)
        return cache[h]

    def step(self, r, u, h: float | None = None) -> np.ndarray:
        """One backward-Euler step of h [s] (default dt) with the nearest points' models,
        u held; r (N, d), u (N, n_u)."""
        r, u = np.atleast_2d(np.asarray(r, float)), np.atleast_2d(np.asarray(u, float))
        Ad, Bd, cd = self.discrete(self.dt if h is None else float(h))
        i = self.nearest(r)
        return np.einsum("nij,nj->ni", Ad[i], r) + np.einsum("nij,nj->ni", Bd[i], u) + cd[i]

    def simulate(self, r0: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Roll-out (T + 1, d) from r0 under inputs u (T, n_u) held over each step."""
        r = np.empty((len(u) + 1, self.dim))
        r[0] = r0
        for k, uk in enumerate(np.asarray(u, float)):
            r[k + 1] = self.step(r[k], uk)[0]
        return r

    def tip(self, r) -> np.ndarray:
        return np.atleast_2d(r) @ self.H.T + self.g

    def one_step_errors(self) -> np.ndarray:
        """Relative one-step errors on the stored training runs (n_runs, T): max over
        positions and velocities of ||r_hat - r|| / max(||r||, floor)."""
        out = []
        floors = np.asarray(self.info["floors"])
        for R, Uk in zip(self.train_r.astype(float), self.train_u.astype(float)):
            pred = self.step(R[:-1], Uk)
            out.append(_relative_error(pred, R[1:], self.n_modes, floors))
        return np.array(out)

    # -- PlanningModel protocol --------------------------------------------------------------
    def check(self, spec) -> None:
        """Raise ValueError unless the episode is on the FE trunk this set was built on and
        the controller was given the simulator (privileged)."""
        got = (spec.robot_name, float(spec.dt), int(spec.n_u), int(spec.n_w))
        want = (self.robot, float(self.dt), self.n_u, self.n_w)
        if got[0] != want[0] or abs(got[1] - want[1]) > 1e-12 or got[2:] != want[2:]:
            raise ValueError(f"TPWL model for (robot, dt, n_u, n_w) = {want}, episode has {got}")
        if spec.robot is None:
            raise ValueError("TPWL reads the simulator's full FE state: it needs a privileged "
                             "spec (spec.robot)")
        fe = TrunkFE(spec.robot)
        # the mesh and the FE formulation must be the set's; the material (E, nu, mass,
        # damping) may differ: that is model mismatch (the leaderboard's mismatch condition)
        if fe.n_q != len(self.x_ref) or (self.fingerprint and
                                         _structure(fe.fingerprint) != _structure(self.fingerprint)):
            raise ValueError("the episode's trunk is not the FE mesh or formulation this TPWL set "
                             "was built on; rebuild it (python -m baselines.tpwl)")

    def localise(self, history, spec):
        """(the TPWL set as a local model, r0 from the simulator's full state now)."""
        fe = TrunkFE(spec.robot) if getattr(self, "_fe_of", None) is not spec.robot else self._fe
        self._fe, self._fe_of = fe, spec.robot
        if not hasattr(self, "_local"):
            self._local = _TPWLLocal(self)
        return self._local, self.reduce(fe.positions(), fe.velocities())

    def static_inputs(self, z):
        return None

    # -- files ------------------------------------------------------------------------------------
    def save(self, path) -> str:
        meta = {"kind": KIND, "format_version": VERSION, "robot": self.robot, "dt": self.dt,
                "fingerprint": self.fingerprint, "settings": to_jsonable(self.settings),
                "info": to_jsonable(self.info)}
        n = self.n_modes
        if not (np.array_equal(self.A[:, :n], np.broadcast_to(
                np.hstack([np.zeros((n, n)), np.eye(n)]), self.A[:, :n].shape))
                and not self.B[:, :n].any() and not self.c[:, :n].any()):
            raise ValueError("TPWL local models must have q_r' = v_r (the file stores only "
                             "their acceleration rows)")
        arrays = {k: getattr(self, k) for k in ("U", "x_ref", "r_pts", "u_pts", "H", "g",
                                                 "train_r", "train_u")}
        arrays.update(A_acc=self.A[:, n:], B_acc=self.B[:, n:], c_acc=self.c[:, n:])
        self.hash = atomic_write_npz(path, meta, arrays)
        return self.hash

    @classmethod
    def load(cls, path) -> "TPWLModel":
        meta, a = read_npz(path, KIND, (VERSION,))
        try:
            P, n = a["A_acc"].shape[:2]
            A = np.concatenate([np.broadcast_to(np.hstack([np.zeros((n, n)), np.eye(n)]),
                                                (P, n, 2 * n)), a["A_acc"]], axis=1)
            B = np.concatenate([np.zeros_like(a["B_acc"]), a["B_acc"]], axis=1)
            c = np.concatenate([np.zeros_like(a["c_acc"]), a["c_acc"]], axis=1)
            return cls(meta["robot"], float(meta["dt"]), a["U"], a["x_ref"], a["r_pts"],
                       a["u_pts"], A, B, c, a["H"], a["g"], a["train_r"],
                       a["train_u"], meta.get("fingerprint", ""), meta.get("settings", {}),
                       meta.get("info", {}), meta["hash"])
        except KeyError as e:
            raise SSMFileError(f"{path}: TPWL model lacks the field {e}") from None


class _TPWLLocal:
    """The TPWL set as the MPC core's LocalModel: the nearest point's model at each node."""

    def __init__(self, model: TPWLModel) -> None:
        self.m = model
        self.u_s = np.full(model.n_u, np.nan)

    def rhs(self, r, u):
        m, r, u = self.m, np.atleast_2d(r), np.atleast_2d(u)
        i = m.nearest(r)
        return np.einsum("nij,nj->ni", m.A[i], r) + np.einsum("nij,nj->ni", m.B[i], u) + m.c[i]

    def step(self, r, u, h: float):
        return self.m.step(r, u, h)

    def linearise(self, r_ref, u_ref):
        from controllers.mpc.model import Linearisation
        m = self.m
        i = m.nearest(np.atleast_2d(r_ref))
        N = len(i)
        return Linearisation(A=m.A[i].copy(), B=m.B[i].copy(), c=m.c[i].copy(),
                             H=np.broadcast_to(m.H, (N,) + m.H.shape).copy(),
                             g=np.broadcast_to(m.g, (N, m.n_w)).copy())


def _relative_error(pred, true, n: int, floors) -> np.ndarray:
    eq = np.linalg.norm(pred[..., :n] - true[..., :n], axis=-1) / np.maximum(
        np.linalg.norm(true[..., :n], axis=-1), floors[0])
    ev = np.linalg.norm(pred[..., n:] - true[..., n:], axis=-1) / np.maximum(
        np.linalg.norm(true[..., n:], axis=-1), floors[1])
    return np.maximum(eq, ev)


def _backward_euler(A, B, c, h: float):
    """(A_d, B_d, c_d) = ((I - h A)^-1, h A_d B, h A_d c) of local models A (P, d, d),
    B (P, d, n_u), c (P, d)."""
    Ad = np.linalg.inv(np.eye(A.shape[-1]) - h * A)
    return Ad, h * Ad @ B, h * np.einsum("nij,nj->ni", Ad, c)


def _local_model(fe, U, x_ref, u, h: float):
    """(r_i, A, B, c) of the local model at fe's current state (x_i, v_i) and tensions u.

    Galerkin-projected Jacobians, with the damping C - h (K - K_step) (so that the
    backward-Euler step at h = dt linearises the simulator's step, whose implicit part
    uses K_step, K_w for the trunk, where backward Euler of the continuous model has K),
    and the constant term f_i set so that the step from the point itself is the
    simulator's step projected on U::

        q_r' = v_r
        v_r' = -K' (q_r - q_r,i) - C' v_r + B' (u - u_i) + f_i,
        K' = M_r^-1 K_r, C' = M_r^-1 C_r, B' = M_r^-1 B_r,
        (I + h C' + h^2 K') v_r* = v_r,i + h f_i,  v_r* = U^T S^-1 (M v_i + h F(x_i, u_i)),

    S = M + h C + h^2 K_step (the simulator's step is v_+ = S^-1 (M v + h F(x, u))).
    The Galerkin constant f_i = M_r^-1 U^T F_i would give v_r* = (U^T S U)^-1 U^T (...)
    instead, which misses the stiff out-of-basis part of the solve: on the trunk its
    one-step velocity error at the point itself reaches 35%.
    """
    from scipy import sparse
    from scipy.sparse.linalg import splu

    M, C, K, Ks, Bm, F = fe.matrices(u)
    n = U.shape[1]
    Bm = _dense(Bm)
    Mr, Kr = U.T @ (M @ U), U.T @ (K @ U)
    Cr = U.T @ (C @ U) - h * (Kr - U.T @ (Ks @ U))
    Minv = np.linalg.inv(Mr)
    Kp, Cp, Bp = Minv @ Kr, Minv @ Cr, Minv @ (U.T @ Bm)
    x, v = fe.positions(), fe.velocities()
    qi, vi = (x - x_ref) @ U, v @ U
    S = sparse.csc_matrix(M) + h * sparse.csc_matrix(C) + h * h * sparse.csc_matrix(Ks)
    v_next = U.T @ splu(S).solve(M @ v + h * np.asarray(F, float))
    f = ((np.eye(n) + h * Cp + h * h * Kp) @ v_next - vi) / h
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Kp, -Cp]])
    B = np.concatenate([np.zeros((n, Bm.shape[1])), Bp])
    c = np.concatenate([np.zeros(n), f + Kp @ qi - Bp @ np.asarray(u, float)])
    return np.concatenate([qi, vi]), A, B, c


def build(fe=None, n_runs: int = 5, t_run: float = 2.0, u_max: float = 250.0,
          knot_dt: float = 0.3, n_modes: int = 14, threshold: float = 0.1,
          floor_share: float = 0.05, seed: int = 0, max_refine: int = 20, inputs=None,
          progress: bool = True) -> TPWLModel:
    """Build a TPWL set on an FE system (default: a new Trunk), see the module docstring.

    ``inputs``: a list of (T, n_u) training input sequences replacing the Latin-hypercube
    ones. Simulates each run twice (snapshots for the POD, then the roll-out rule), and
    again up to its last failing step in each refinement pass. ``max_refine``: the cap on
    the refinement passes (0: the roll-out rule alone).
    """
    from tqdm.auto import tqdm

    t0 = time.perf_counter()
    if fe is None:
        from assm_gym.robots import make_robot
        fe = TrunkFE(make_robot("trunk"))
    if inputs is None:
        n = int(round(t_run / fe.dt))
        rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(n_runs)]
        inputs = [lhs_inputs(n, fe.dt, u_max, knot_dt, fe.n_u, g) for g in rngs]
    inputs = [np.clip(np.asarray(u, float), fe.u_low, fe.u_high) for u in inputs]
    total = sum(len(u) for u in inputs)
    # pass 1: snapshots
    X, V = [], []
    bar = tqdm(total=2 * total, desc="TPWL training runs", disable=not progress, unit="step")
    for u in inputs:
        fe.reset()
        xs, vs = [fe.positions()], [fe.velocities()]
        for uk in u:
            fe.step(uk)
            xs.append(fe.positions())
            vs.append(fe.velocities())
            bar.update(1)
        X.append(np.array(xs))
        V.append(np.array(vs))
    x_ref = X[0][0].copy()
    D = np.concatenate(X) - x_ref
    _, S, Wt = np.linalg.svd(D, full_matrices=False)
    if n_modes > len(S):
        raise ValueError(f"n_modes = {n_modes} exceeds the {len(S)} snapshot directions")
    U = Wt[:n_modes].T.copy()
    energy = float(np.sum(S[:n_modes] ** 2) / np.sum(S ** 2))
    R = [np.concatenate([(x - x_ref) @ U, v @ U], axis=1) for x, v in zip(X, V)]
    del X, V, D
    allr = np.concatenate(R)
    floors = floor_share * np.array([np.linalg.norm(allr[:, :n_modes], axis=1).max(),
                                     np.linalg.norm(allr[:, n_modes:], axis=1).max()])
    floors = np.maximum(floors, 1e-12)
    # pass 2: linearisation points along the runs
    H = np.zeros((fe.n_w, 2 * n_modes))
    H[:, :n_modes] = U[fe.tip_rows]
    g = x_ref[fe.tip_rows] - fe.z_offset
    pts, steps, where = [], [], set()          # local models, their steps, (run, k) of each
    model = None

    def add(u, at):
        pts.append((*_local_model(fe, U, x_ref, u, fe.dt), np.asarray(u, float)))
        _, A, B, c, _ = pts[-1]
        steps.append([a[0] for a in _backward_euler(A[None], B[None], c[None], fe.dt)])
        where.add(at)

    def assemble():
        ri, A, B, c, ui = (np.array(a) for a in zip(*pts))
        m = TPWLModel(fe.name, fe.dt, U, x_ref, ri, ui, A, B, c, H, g,
                      np.zeros((0, 1, 2 * n_modes)), np.zeros((0, 0, fe.n_u)))
        # the steps of the points so far, kept as they were added (TPWLModel.discrete's cache)
        m.__dict__["_steps"] = {fe.dt: tuple(np.array(a) for a in zip(*steps))}
        return m

    for j, (u, Rrun) in enumerate(zip(inputs, R)):
        fe.reset()
        if not pts:
            add(u[0], (j, 0))
            model = assemble()
        r_hat, fresh = Rrun[0].copy(), True
        for k, uk in enumerate(u):
            r_next = model.step(r_hat, uk)[0]
            if not fresh and _relative_error(r_next, Rrun[k + 1], n_modes, floors) > threshold:
                add(uk, (j, k))               # at the state the failing step starts from
                model = assemble()
                r_hat = Rrun[k].copy()
                r_next = model.step(r_hat, uk)[0]
            fresh = False
            fe.step(uk)
            bar.update(1)
            r_hat = r_next
    bar.close()
    n_rollout = len(pts)
    # pass 3: refinement by the one-step error, with the blending the model uses
    R32 = [r.astype(np.float32).astype(float) for r in R]     # as stored in the file
    added, unfixable = [], 0
    for _ in range(max_refine):
        bad = []
        for j, (u, Rrun) in enumerate(zip(inputs, R32)):
            e = _relative_error(model.step(Rrun[:-1], u), Rrun[1:], n_modes, floors)
            bad += [(j, int(k)) for k in np.flatnonzero(e > threshold)]
        unfixable = sum(b in where for b in bad)
        bad = [b for b in bad if b not in where]
        if not bad:
            break
        added.append(len(bad))
        for j in sorted({b[0] for b in bad}):
            ks = sorted(k for jj, k in bad if jj == j)
            fe.reset()
            for k in range(ks[-1] + 1):
                if k in ks:
                    add(inputs[j][k], (j, k))
                fe.step(inputs[j][k])
        model = assemble()
    model.train_r = np.array(R, dtype=np.float32)
    model.train_u = np.array(inputs, dtype=np.float32)
    model.fingerprint = getattr(fe, "fingerprint", "")
    model.settings = dict(n_runs=len(inputs), t_run=float(total / len(inputs) * fe.dt),
                          u_max=u_max, knot_dt=knot_dt, n_modes=n_modes, threshold=threshold,
                          floor_share=floor_share, seed=seed, blending="nearest",
                          max_refine=max_refine, local_model="galerkin, exact constant")
    model.info = dict(n_points=len(pts), n_rollout_points=n_rollout, refine_added=added,
                      refine_unfixable=unfixable, dim=2 * n_modes, pod_energy=energy,
                      pod_energy_2x=float(np.sum(S[:2 * n_modes] ** 2) / np.sum(S ** 2)),
                      floors=floors.tolist(), n_snapshots=int(len(allr)),
                      build_s=round(time.perf_counter() - t0, 1))
    errs = model.one_step_errors()
    model.info["one_step_error_max"] = float(errs.max())
    model.info["one_step_error_median"] = float(np.median(errs))
    return model


def load_tpwl(path=None) -> TPWLModel:
    """A TPWL set from ``path`` (default: the shipped trunk set)."""
    return TPWLModel.load(MODELS / "trunk_tpwl.npz" if path is None else path)


def tpwl_mpc(env_id: str, preset: str = "paper", **overrides):
    """The ``tpwl`` entry (trunk tracks only): the shipped set on the MPC core with the
    TPWL row of the closed-loop table for the track's task family
    (``controllers.mpc.closed_loop(..., model="tpwl")``: the total input cost, as TPWL has
    no static map). Privileged. The default "paper" preset is the seed's comparison
    (Qz = I, Ru = 1e-3 I for every trunk model); ``preset="tuned"`` is TPWL's row of the
    recorded sweep (``benchmarks/mpc_sweep.py``)."""
    from controllers.mpc import MPC, closed_loop, env_family
    robot, family = env_family(env_id)
    if robot != "trunk":
        raise ValueError(f"TPWL needs the FE model: trunk tracks only, not {env_id!r}")
    settings = closed_loop(robot, family, preset, model="tpwl").settings
    return MPC(load_tpwl(), settings, name="tpwl", **overrides)


# -- command line ----------------------------------------------------------------------------------
def main(argv=None) -> int:
    """Entry point of ``assm-tpwl``: build the trunk's TPWL model set and write it."""
    ap = argparse.ArgumentParser(prog="assm-tpwl", description="Build the trunk's TPWL reduced "
                                 "model set (Latin-hypercube training runs, POD basis, "
                                 "linearisation points by the 10% roll-out error, refined "
                                 "by the 10% one-step error) and write it.",
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("-o", "--out", default="models/trunk_tpwl.npz",
                    help="model file, relative to the current folder, untracked: the shipped "
                         "one, baselines/models/trunk_tpwl.npz, is replaced only by naming it "
                         "here")
    ap.add_argument("--runs", type=at_least(1), default=DEFAULTS["n_runs"], help="training runs")
    ap.add_argument("--t-run", type=positive, default=DEFAULTS["t_run"], help="run length [s]")
    ap.add_argument("--u-max", type=positive, default=DEFAULTS["u_max"], help="input bound [mN]")
    ap.add_argument("--knot-dt", type=positive, default=DEFAULTS["knot_dt"],
                    help="knot spacing of the input sequences [s]")
    ap.add_argument("--modes", type=at_least(1), default=DEFAULTS["n_modes"],
                    help="POD modes; the reduced state has 2 x modes dimensions")
    ap.add_argument("--threshold", type=positive, default=DEFAULTS["threshold"],
                    help="relative roll-out error that adds a point")
    ap.add_argument("--floor-share", type=positive, default=DEFAULTS["floor_share"],
                    help="error denominator floor, share of the largest training norm")
    ap.add_argument("--max-refine", type=at_least(0), default=DEFAULTS["max_refine"],
                    help="refinement passes by the one-step error; 0 keeps the roll-out rule only")
    ap.add_argument("--seed", type=int, default=DEFAULTS["seed"], help="seed of the training runs")
    ap.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    a = ap.parse_args(argv)
    try:
        m = build(n_runs=a.runs, t_run=a.t_run, u_max=a.u_max, knot_dt=a.knot_dt,
                  n_modes=a.modes, threshold=a.threshold, floor_share=a.floor_share,
                  seed=a.seed, max_refine=a.max_refine, progress=not a.quiet)
    except ValueError as e:
        print(f"assm-tpwl: {e}", file=sys.stderr)
        return 2
    h = m.save(a.out)
    i = m.info
    print(f"TPWL: {i['n_points']} local models of dimension {i['dim']} ({m.n_modes} POD modes, "
          f"energy kept {100 * i['pod_energy']:.4f}%) from {i['n_snapshots']} snapshots")
    print(f"points: {i['n_rollout_points']} by the roll-out rule, then {i['refine_added']} "
          f"added by the refinement passes")
    print(f"one-step error on the training runs: max {100 * i['one_step_error_max']:.2f}%, "
          f"median {100 * i['one_step_error_median']:.2f}% (threshold {100 * a.threshold:g}%); "
          f"build {i['build_s']:.1f} s")
    print(f"wrote {a.out} (hash {h[:12]})")
    return 0


if __name__ == "__main__":
    sys.exit(main())

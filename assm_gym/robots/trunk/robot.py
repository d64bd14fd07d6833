"""The soft trunk robot: a corotational FE model with 8 cables (docs/robots.md, "The soft trunk").

Units inside: mm, kg, s (force mN, stiffness mN/mm, stress kPa). World frame z up,
base clamped at z = 0, the trunk hanging along -z. Inputs u = [L0..L3, S0..S3], the
cable tensions in mN, 0 <= u_i <= 800.

Dynamics: M x'' = f(x) + f_g + B(x) u - C x', with f the corotational elastic force
(by default with its volumetric part averaged over the three tets of each mesh
prism, a B-bar that relieves volumetric locking; ``volumetric="tet"`` for plain
linear tets) plus a per-tet volume barrier that is zero while det F >= J0 = 0.5 and
resists collapse beyond (``barrier``; :func:`.fem.barrier_terms`, docs/robots.md), M the
lumped mass (42 g in all, the same at every node), f_g gravity, C = a M + b K_w Rayleigh
damping (a = b = 0.1) on the warped stiffness K_w = R K0 R^T (with the barrier's
Gauss-Newton stiffness where it acts). One linearised implicit Euler step per dt (the
reference model's semantics; halved where it would invert a tet):

    (M (1 + h a) + h (h + b) K_w) dv = h [f(x) + f_g + B u - a M v - (h + b) K_w v],
    v <- v + dv,   x <- x + h v,

solved, with the banded (envelope) Cholesky of :mod:`.fem`, for the new velocity v + dv itself:
moving A v to the right-hand side cancels its K_w v terms,

    (M (1 + h a) + h (h + b) K_w) (v + dv) = M v + h [f(x) + f_g + B u],

the same step without the product K_w v. The cable forces are explicit.

State (``Trunk.state``): ``[x (3N), v (3N), q (4E')]``: node positions [mm] and
velocities [mm/s] of all N nodes (the FE phase space, n = 6N; ``fe_state``), then the
rotation cache (one unit quaternion per tet that has a free node) that makes the
warm-started polar decomposition, hence the trajectory, reproducible bit for bit
after a state is restored. Assigning a state of length 6N recomputes the rotations.

Matrices for TPWL (``mass_matrix``, ``tangent_stiffness``, ``damping_matrix``,
``input_matrix``) are over the free DOFs: ``x.ravel()[free_dofs]``.
"""
from __future__ import annotations

import hashlib
import time

import numpy as np
from scipy import sparse
from scipy.sparse.linalg import splu

from ..base import Robot, SimulationDiverged
from ..params import Parameter
from . import fem
from .cables import CABLE_OFFSET, N_CABLES, Cables
from .mesh import TrunkMesh, build_mesh, tet_quality

_REST_CACHE: dict = {}


class Trunk(Robot):
    """The cable-driven soft trunk (see the module docstring).

    Args:
        ds, ds_flank, grading, n_rings: mesh resolution (:func:`.mesh.build_mesh`);
            the default mesh has 657 nodes (73 layers of a centre and a ring of 8)
            and 1728 tets, near the reference's 709 nodes: one slab between
            notches, three per notch flank, graded toward the neck.
        E: Young's modulus [kPa]; nu: Poisson ratio.
        mass: total mass [kg], lumped at the nodes.
        lumping: ``"uniform"`` (default) gives every node mass / N, the clamped ones
            too, as the reference SOFA scene's UniformMass does; ``"volume"`` gives each node its tets'
            share rho V / 4. The uniform lumping puts more mass low on the tapered
            trunk, which softens the bending pair and its damping to the
            reference's (about -1.9 +- 11.1i; by volume about -3.8 +- 12.6i).
        rayleigh: (a [1/s], b [s]) of C = a M + b K_w.
        gravity: gravitational acceleration along -z [mm/s^2] (0 for none).
        dt: step [s].
        polar_iters: Mueller iterations per tet per step (warm-started).
        mesh: a prebuilt :class:`.mesh.TrunkMesh` (overrides the resolution).
        barrier: (J0, kappa [kPa]) of the volume barrier kappa V_e b(det F_e), zero
            for det F >= J0, so the small-strain model is the plain corotational one;
            kappa ``None`` is the bulk modulus E / (3 (1 - 2 nu)) (1500 kPa). ``None``
            switches it off (the trunk before it: tets invert under large tensions).
        volumetric: ``"prism"`` (default) averages the volumetric strain over
            each prism of three tets (a B-bar), which relieves most of the
            volumetric locking that nu = 0.45 causes in this structured mesh;
            ``"tet"`` evaluates it per tet, as plain linear tets do (stiffer and
            faster: the band is one layer of nodes).
        physical: physical parameters by name (:meth:`physical_parameters`: ``E``
            [kPa], ``nu``, ``rho`` [kg/m^3], ``damping`` (a scale of C), ``cable_offset``
            [mm]), overriding ``E``, ``nu``, ``mass`` and scaling ``rayleigh``.

    The tip (:meth:`tip`) is measured from the rest tip of the trunk as built (before
    ``physical``): a fixed point of the world frame, so a softer or heavier trunk set
    by :meth:`set_physical` rests with its tip lower, as a real one would.
    """

    name = "trunk"
    n_u = N_CABLES
    n_w = 3
    units = "mm"
    input_units = "mN"
    length_scale = 195.0

    def __init__(self, ds: float = 11.0, ds_flank: float = 1.15, grading: float = 2.0,
                 n_rings: int | tuple = (8,),
                 E: float = 450.0, nu: float = 0.45, mass: float = 0.042,
                 rayleigh: tuple[float, float] = (0.1, 0.1), gravity: float = 9810.0,
                 dt: float = 0.01, polar_iters: int = 2,
                 mesh: TrunkMesh | None = None, volumetric: str = "prism",
                 lumping: str = "uniform",
                 barrier: tuple[float, float | None] | None = (0.5, None),
                 physical: dict | None = None) -> None:
        super().__init__()
        if dt <= 0 or E <= 0 or not 0 <= nu < 0.5 or mass <= 0 or polar_iters < 1:
            raise ValueError("need dt > 0, E > 0, 0 <= nu < 0.5, mass > 0, polar_iters >= 1")
        self.dt = float(dt)
        self.u_low = np.zeros(N_CABLES)
        self.u_high = np.full(N_CABLES, 800.0)
        self.mesh = mesh if mesh is not None else build_mesh(ds, ds_flank, n_rings,
                                                             grading=grading)
        m = self.mesh
        if not np.all(m.fixed[:m.n_fixed]) or m.n_fixed == 0:
            raise ValueError("the clamped nodes must be a non-empty prefix of the nodes")
        q = tet_quality(m.nodes, m.tets)
        if q.min() <= 0:
            raise ValueError(f"mesh has an inverted or degenerate tet (quality {q.min():.3g})")
        self.params = dict(ds=ds, ds_flank=ds_flank, grading=grading, n_rings=n_rings,
                           E=E, nu=nu, polar_iters=polar_iters,
                           mass=mass, rayleigh=tuple(rayleigh), gravity=gravity,
                           mesh=hashlib.sha1(m.nodes.tobytes() + m.tets.tobytes()).hexdigest())
        self.mu, self.lam = fem.lame(E, nu)
        if volumetric not in ("tet", "prism"):
            raise ValueError("volumetric is 'tet' or 'prism'")
        self.volumetric = volumetric
        self.params["volumetric"] = volumetric
        if lumping not in ("volume", "uniform"):
            raise ValueError("lumping is 'volume' or 'uniform'")
        self.params["lumping"] = lumping
        self._lam_t = self.lam if volumetric == "tet" else 0.0
        if barrier is None:
            self.J0, self.kappa = 0.0, 0.0
        else:
            J0, kappa = barrier
            self.J0 = float(J0)
            self.kappa = E / (3 * (1 - 2 * nu)) if kappa is None else float(kappa)
            if not (0 < self.J0 < 1 and self.kappa > 0):
                raise ValueError("barrier is (J0, kappa) with 0 < J0 < 1 and kappa > 0 [kPa]")
        self.params["barrier"] = (self.J0, self.kappa)
        self._bar_energy = 0.0
        self.n_halvings = 0         # control steps taken in halves (see _advance)
        self.alpha, self.beta = map(float, rayleigh)
        self.polar_iters = int(polar_iters)
        self.n_fixed = m.n_fixed
        self.n_nodes = m.n_nodes
        self.tip_node = m.tip_node
        # tets touching a free node carry all the physics
        active = (m.tets >= self.n_fixed).any(axis=1)
        self.tets = np.ascontiguousarray(m.tets[active])
        self.g, self.vol = fem.reference_gradients(m.nodes, self.tets)
        vol_all = fem.reference_gradients(m.nodes, m.tets)[1]
        if lumping == "uniform":
            self.m_node = np.full(m.n_nodes, mass / m.n_nodes)
        else:
            rho = mass / vol_all.sum()
            self.m_node = np.zeros(m.n_nodes)
            np.add.at(self.m_node, m.tets.ravel(), np.repeat(rho * vol_all / 4.0, 4))
        self.f_grav = np.zeros((m.n_nodes, 3))
        self.f_grav[:, 2] = -gravity * self.m_node
        self.cables = Cables(m.nodes, m.tets)
        nf = m.n_nodes - self.n_fixed
        self.n_free = 3 * nf
        self.free_dofs = np.arange(3 * self.n_fixed, 3 * m.n_nodes)
        self.m_free = np.repeat(self.m_node[self.n_fixed:], 3)
        prism_on = (m.prisms >= self.n_fixed).any(axis=1)
        assert np.array_equal(np.repeat(prism_on, 3), active)
        self.pnodes = np.ascontiguousarray(m.prisms[prism_on])
        self.pslot = np.array([[int(np.flatnonzero(self.pnodes[e // 3] == n)[0])
                                for n in self.tets[e]] for e in range(len(self.tets))],
                              dtype=np.int64)
        self.pvol = self.vol.reshape(-1, 3).sum(axis=1)
        self._press = np.zeros(len(self.tets) if volumetric == "prism" else 0)
        self._bvec = np.zeros((len(self.pnodes), 6, 3))
        self._ppattern = fem.SparsePattern(self.pnodes, self.n_fixed, m.n_nodes)
        self.kd = m.half_bandwidth(prisms=volumetric == "prism")
        self._ab = np.zeros((self.kd + 1, self.n_free), order="F")
        self._ab_flat = self._ab.reshape(-1, order="F")       # a view
        self._no_ab = np.zeros(0)
        self._f = np.zeros((m.n_nodes, 3))
        self._kv = np.zeros((m.n_nodes, 3))
        self._trace = np.zeros(len(self.tets))              # element_pass -> prism_pass
        self._hvec = np.zeros((len(self.tets), 4, 3))
        self._pattern = fem.SparsePattern(self.tets, self.n_fixed, m.n_nodes)
        # the band's envelope (the tets' pattern, with the prisms' where they couple)
        pat = self._ppattern if volumetric == "prism" else self._pattern
        self._band_ext = fem.pattern_envelope(pat.rows, pat.cols, self.n_free)
        self.x = m.nodes.copy()
        self.v = np.zeros_like(self.x)
        self.q = np.zeros((len(self.tets), 4))
        self.q[:, 0] = 1.0
        self.timing = None          # set to a dict to accumulate per-phase seconds
        self._rest = self._rest_state()
        # the physical parameters as built (their table: physical_parameters)
        self._volume = float(vol_all.sum())                      # [mm^3]
        self._built = dict(E=float(E), nu=float(nu), mass=float(mass),
                           rayleigh=(self.alpha, self.beta), kappa=barrier and barrier[1],
                           m_node=self.m_node.copy())
        self._physical = {"E": float(E), "nu": float(nu), "rho": self._rho(mass),
                          "damping": 1.0, "cable_offset": CABLE_OFFSET}
        n = self.tip_node
        self._tip_origin = self._rest[3 * n:3 * n + 3].copy()    # the tip's world origin
        self.reset()
        if physical:
            self.set_physical(physical)

    def __setstate__(self, state: dict) -> None:
        # copy and pickle store _ab_flat as an array of its own: the kernels write the
        # band into it and the solve reads _ab, so a copy must get the view back
        self.__dict__.update(state)
        self._ab_flat = self._ab.reshape(-1, order="F")

    # -- physical parameters ----------------------------------------------------------
    def _rho(self, mass: float) -> float:
        """The density [kg/m^3] of a trunk of ``mass`` [kg] on this mesh's volume."""
        return mass / (self._volume * 1e-9)

    def physical_parameters(self) -> dict:
        """``E`` [kPa], ``nu``, ``rho`` [kg/m^3], ``damping`` (the scale of the Rayleigh
        damping C = damping (a M + b K_w)), ``cable_offset`` [mm] (every cable's distance
        from the axis at the base; the points below scale with it). Valid: E and rho from
        a quarter to four times nominal, nu 0.3 .. 0.48 (the B-bar relieves locking up to
        there), damping 0 .. 5, the offset 5 .. 10.5 mm (above 10.65 mm a cable point
        leaves a notch flank's surface)."""
        rho = self._rho(0.042)
        return {p.name: p for p in (
            Parameter("E", 450.0, "kPa", 112.5, 1800.0, "Young's modulus"),
            Parameter("nu", 0.45, "-", 0.3, 0.48, "Poisson's ratio"),
            Parameter("rho", rho, "kg/m^3", 0.25 * rho, 4.0 * rho,
                      "density (nominal: 42 g on the mesh's volume)"),
            Parameter("damping", 1.0, "-", 0.0, 5.0,
                      "scale of the Rayleigh damping (a, b) = (0.1 1/s, 0.1 s)"),
            Parameter("cable_offset", CABLE_OFFSET, "mm", 5.0, 10.5,
                      "the cables' distance from the axis at the base"),
        )}

    def _apply_physical(self, values: dict) -> None:
        """Rebuild what the values change: the Lame constants and the barrier's bulk
        modulus (arguments of the numba passes, so nothing recompiles), the lumped masses
        and gravity, the Rayleigh coefficients, the cable embedding; then the rest state
        (one Newton solve with load stepping, ~0.2 s, cached per parameter set)."""
        self._physical.update(values)
        p, b = self._physical, self._built
        E, nu = p["E"], p["nu"]
        self.mu, self.lam = fem.lame(E, nu)
        self._lam_t = self.lam if self.volumetric == "tet" else 0.0
        if self.kappa != 0.0 and b["kappa"] is None:
            self.kappa = E / (3 * (1 - 2 * nu))
        mass = b["mass"] if p["rho"] == self._rho(b["mass"]) else p["rho"] * self._volume * 1e-9
        self.m_node = b["m_node"] * (mass / b["mass"])
        gravity = self.params["gravity"]
        self.f_grav = np.zeros((self.n_nodes, 3))
        self.f_grav[:, 2] = -gravity * self.m_node
        self.m_free = np.repeat(self.m_node[self.n_fixed:], 3)
        self.alpha, self.beta = (p["damping"] * c for c in b["rayleigh"])
        if "cable_offset" in values:
            self.cables = Cables(self.mesh.nodes, self.mesh.tets, p["cable_offset"])
        self.params.update(E=E, nu=nu, mass=mass, rayleigh=(self.alpha, self.beta),
                           barrier=(self.J0, self.kappa))
        self.params.pop("cable_offset", None)    # keyed only off nominal: the built rest is found again
        if p["cable_offset"] != CABLE_OFFSET:
            self.params["cable_offset"] = p["cable_offset"]
        self._rest = self._rest_state()

    # -- forces --------------------------------------------------------------------
    def _exact_rotations(self, x: np.ndarray, q: np.ndarray) -> float:
        """Exact polar rotations at positions x into q; returns min det F."""
        jmin = fem.element_pass(x, x, self.tets, self.g, self.vol, self.mu,
                                self._lam_t, q, 0, 0.0, self._no_ab, 1, 0,
                                self._f, self._kv, False, self._trace, self._hvec)
        self._vol_energy = self._prism(x, x, q, 0.0, self._no_ab, False)
        self._bar_energy = self._barrier(x, x, 0.0, self._no_ab, False)
        return jmin

    def _prism(self, x, v, q, kscale, ab, with_kv) -> float:
        """Add the prism-averaged volumetric terms (volumetric="prism") to the
        force/K_w v buffers and the band; returns their energy [uJ]."""
        if self.volumetric != "prism":
            return 0.0
        return fem.prism_pass(v, self.tets, self.vol, self._trace, self._hvec, self.pnodes,
                              self.pslot, self.pvol, self.lam, kscale, ab, self.kd + 1,
                              self.n_fixed, self._f, self._kv, with_kv, self._press,
                              self._bvec)

    def _barrier(self, x, v, kscale, ab, with_kv) -> float:
        """Add the volume barrier's force (and stiffness into the band) to the force/K v
        buffers; returns its energy [uJ] (0 while every det F >= J0)."""
        if self.kappa == 0.0:
            return 0.0
        energy, _, _ = fem.barrier_pass(x, v, self.tets, self.g, self.vol, self.kappa,
                                        self.J0, kscale, ab, self.kd + 1, self.n_fixed,
                                        self._f, self._kv, with_kv)
        return energy

    def _total_force(self, x: np.ndarray, u: np.ndarray, q: np.ndarray) -> np.ndarray:
        """f(x) + f_g + B(x) u (N, 3) [mN] with exact rotations (stored in q)."""
        jmin = self._exact_rotations(x, q)
        if not jmin > 0:
            raise SimulationDiverged(f"trunk: inverted element (det F = {jmin:.3g})")
        f = self._f + self.f_grav
        self.cables.forces(x, u, f)
        return f

    def _potential(self, x: np.ndarray, u: np.ndarray, q: np.ndarray) -> float:
        """Total potential energy [uJ]: elastic + gravity + sum_i u_i L_i(x)."""
        self._exact_rotations(x, q)
        el = fem.elastic_energy(x, self.tets, self.g, self.vol, self.mu, self._lam_t, q)
        el += self._vol_energy + self._bar_energy
        return el - float(np.sum(self.f_grav * x)) + float(u @ self.cables.lengths(x))

    def _stiffness(self, x: np.ndarray, q: np.ndarray, consistent: bool = True,
                   u: np.ndarray | None = None) -> sparse.csr_matrix:
        """-d(force)/dx over the free DOFs [mN/mm] at x with rotations q:
        consistent tangent (or K_w) plus the cable stiffness for tensions u."""
        blocks = np.empty((len(self.tets), 12, 12))
        fem.tangent_blocks(x, self.tets, self.g, self.vol, self.mu, self._lam_t, q,
                           consistent, self._press, blocks)
        if self.kappa > 0:
            fem.barrier_blocks(x, self.tets, self.g, self.vol, self.kappa, self.J0,
                               consistent, blocks)
        K = self._pattern.assemble(blocks)
        if self.volumetric == "prism":     # lam / V_p b b^T (press, b set at x, q)
            bf = self._bvec.reshape(len(self.pnodes), 18)
            pb = (self.lam / self.pvol)[:, None, None] * bf[:, :, None] * bf[:, None, :]
            K = K + self._ppattern.assemble(pb)
        if u is not None and np.any(u > 0):
            r, c, b = self.cables.hessian_blocks(x, u)
            keep = (r >= self.n_fixed) & (c >= self.n_fixed)
            r, c, b = r[keep] - self.n_fixed, c[keep] - self.n_fixed, b[keep]
            rows = np.broadcast_to(3 * r[:, None, None] + np.arange(3)[None, :, None], b.shape)
            cols = np.broadcast_to(3 * c[:, None, None] + np.arange(3)[None, None, :], b.shape)
            K = K + sparse.csr_matrix((b.ravel(), (rows.ravel(), cols.ravel())),
                                      shape=K.shape)
        return K

    # -- statics -------------------------------------------------------------------
    def _newton(self, x: np.ndarray, u: np.ndarray, q: np.ndarray, tol: float = 1e-7,
                max_iter: int = 60) -> np.ndarray:
        """Newton with the consistent tangent and a backtracking line search on the
        potential energy, from positions x; returns the static positions."""
        x = x.copy()
        nf = self.n_fixed
        for it in range(max_iter):
            f = self._total_force(x, u, q)
            r = f[nf:].ravel()
            if np.max(np.abs(r)) < tol:
                return x
            K = self._stiffness(x, q, True, u)
            try:
                dx = splu(K.tocsc()).solve(r)
                descent = r @ dx > 0
            except RuntimeError:
                descent = False
            if not descent:
                # indefinite tangent (near buckling under large tensions): blend it toward
                # K_w (SPD) only as far as a descent direction needs; K_w alone takes
                # creeping steps along a soft mode
                Kw = self._stiffness(x, q, False, u)
                for s in (0.1, 0.3, 1.0):
                    try:
                        dx = splu(((1 - s) * K + s * Kw).tocsc()).solve(r)
                    except RuntimeError:
                        continue
                    if r @ dx > 0:
                        break
            p0 = self._potential(x, u, q)
            alpha, slope = 1.0, r @ dx
            qt = q.copy()
            while True:
                xt = x.copy()
                xt[nf:] += alpha * dx.reshape(-1, 3)
                try:
                    ok = self._exact_rotations(xt, qt) > 0
                    pt = self._potential(xt, u, qt) if ok else np.inf
                except Exception:
                    pt = np.inf
                if pt <= p0 - 1e-4 * alpha * slope or abs(alpha * slope) < 1e-9 * (1 + abs(p0)):
                    break
                alpha *= 0.5
                if alpha < 1e-6:
                    break
            x = xt
        f = self._total_force(x, u, q)
        res = np.max(np.abs(f[nf:]))
        if res > 1e3 * tol:
            raise RuntimeError(f"trunk: static solve did not converge (|r| = {res:.3g} mN)")
        return x

    def _rest_state(self) -> np.ndarray:
        """The gravity equilibrium under zero input (cached per parameter set)."""
        key = tuple(sorted((k, str(v)) for k, v in self.params.items()))
        if key in _REST_CACHE:
            return _REST_CACHE[key].copy()
        x = self.mesh.nodes.copy()
        q = self.q.copy()
        u0 = np.zeros(N_CABLES)
        fg = self.f_grav.copy()
        for lam in (0.25, 0.5, 0.75, 1.0):       # load stepping on gravity
            self.f_grav = lam * fg
            x = self._newton(x, u0, q)
        self.f_grav = fg
        state = self._pack(x, np.zeros_like(x), q)
        _REST_CACHE[key] = state.copy()
        return state

    def equilibrium(self, u, start=None, relax_steps: int = 0) -> np.ndarray:
        """The static state (zero velocity) under constant tensions ``u`` [mN].

        Newton with the consistent tangent from the gravity rest state (or the
        given ``start`` state), with load stepping (increments of at most 400 mN
        per cable). ``relax_steps`` > 0 first runs that many implicit Euler steps of
        0.05 s under ``u`` from the start (a dynamic relaxation), then Newton from there
        under the whole load: 3-7 times faster from rest at large tensions, the same
        equilibrium to 1e-9 mm where both were compared. Returns a full state (see the
        module docstring).
        """
        u, _ = self.check_input(u)
        start = self._rest if start is None else np.asarray(start, float)
        if relax_steps > 0:
            with self.preserved():
                self.state = start
                for _ in range(relax_steps):
                    self._advance(u, 0.05, 0)
                    if np.max(np.abs(self.v)) < 1.0:       # [mm/s]
                        break
                q = self.q.copy()
                x = self._newton(self.x.copy(), u, q)
            return self._pack(x, np.zeros_like(x), q)
        x0, _, q0 = self._unpack(start)
        n = max(1, int(np.ceil(np.max(u) / 400.0)))
        x, q = x0.copy(), q0.copy()
        for k in range(1, n + 1):
            x = self._newton(x, u * k / n, q)
        return self._pack(x, np.zeros_like(x), q)

    # -- the Robot contract ----------------------------------------------------------
    def reset(self) -> None:
        self.state = self._rest
        self.time = 0.0

    # the halvings of a control step whose linearised Euler step would invert a tet
    MAX_HALVINGS = 4

    def step(self, u) -> int:
        u, n_clipped = self.check_input(u)
        self._advance(u, self.dt, 0)
        self.time += self.dt
        return n_clipped

    def _advance(self, u: np.ndarray, h: float, depth: int) -> None:
        """One linearised implicit Euler step of length h [s] (module docstring). A
        step that would end with an inverted tet (the barrier keeps det F > 0 in
        statics, a linearised step can overshoot it) is taken as two of h / 2
        instead, up to :attr:`MAX_HALVINGS` times; a tet still inverted after them is
        pushed back by the barrier's restoring force in the next steps."""
        a, b = self.alpha, self.beta
        nf = self.n_fixed
        tm = self.timing
        if tm is not None:
            t0 = time.perf_counter()
        q = self.q.copy()
        ab = self._ab
        ab[:] = 0.0
        kscale = h * (h + b)
        jmin = fem.element_pass(self.x, self.v, self.tets, self.g, self.vol, self.mu,
                                self._lam_t, q, self.polar_iters, kscale, self._ab_flat,
                                self.kd + 1, nf, self._f, self._kv, False, self._trace,
                                self._hvec)
        self._prism(self.x, self.v, q, kscale, self._ab_flat, False)
        if jmin < self.J0 + 1e-6:     # the barrier adds nothing while every det F >= J0
            self._barrier(self.x, self.v, kscale, self._ab_flat, False)
        if not jmin > 0 and self.kappa == 0.0:      # nothing pushes an inverted tet back
            raise SimulationDiverged(
                f"trunk: inverted element (det F = {jmin:.3g}) at t = {self.time:.3f} s")
        if tm is not None:
            t1 = time.perf_counter()
        f = self._f
        f += self.f_grav
        self.cables.forces(self.x, u, f)
        rhs = self.m_free * self.v[nf:].ravel() + h * f[nf:].ravel()     # M v + h f
        ab[0] += self.m_free * (1.0 + h * a)
        if tm is not None:
            t2 = time.perf_counter()
        try:
            v_free, _ = fem.banded_solve(ab, rhs, self._band_ext)   # the new velocity v + dv
        except np.linalg.LinAlgError as exc:
            raise SimulationDiverged(f"trunk: {exc} at t = {self.time:.3f} s") from None
        if tm is not None:
            t3 = time.perf_counter()
        v = np.zeros_like(self.v)
        v[nf:] = v_free.reshape(-1, 3)
        x = self.x + h * v
        if not (np.all(np.isfinite(x)) and np.max(np.abs(v)) < 1e6):
            raise SimulationDiverged(f"trunk: non-finite or exploding state at "
                                     f"t = {self.time:.3f} s")
        if depth < self.MAX_HALVINGS and not fem.min_det(x, self.tets, self.g) > 0:
            self.n_halvings += 1
            self._advance(u, 0.5 * h, depth + 1)
            self._advance(u, 0.5 * h, depth + 1)
            return
        self.x, self.v, self.q = x, v, q
        if tm is not None:
            t4 = time.perf_counter()
            for k, d in (("elements", t1 - t0), ("forces_rhs", t2 - t1),
                         ("factor_solve", t3 - t2), ("update", t4 - t3)):
                tm[k] = tm.get(k, 0.0) + d
            tm["steps"] = tm.get("steps", 0) + 1

    def static_jacobian(self, u, state=None) -> np.ndarray:
        """d tip / du (3, 8) [mm/mN] of the static map at the equilibrium ``state`` of
        tensions ``u`` (default: solved here): S K^-1 B, K the consistent tangent with
        the cable stiffness, B = df/du, S the tip node's rows. Analytic: one sparse
        factorisation, where the generic one takes 8 static solves (so the inherited
        :meth:`static_input` takes 0.5-3 min)."""
        u = np.asarray(u, float)
        state = self._static_state(u) if state is None else state
        K = self.tangent_stiffness(state, u).tocsc()
        rows = 3 * (self.tip_node - self.n_fixed) + np.arange(3)
        return splu(K).solve(self.input_matrix(state))[rows]

    def tip(self) -> np.ndarray:
        """Tip displacement from the gravity rest state of the trunk as built [mm], z up
        (with :meth:`set_physical`'s parameters the rest tip moves off 0)."""
        return self.x[self.tip_node] - self._tip_origin

    def tip_position(self) -> np.ndarray:
        """Absolute tip position in the world frame [mm] (base at the origin)."""
        return self.x[self.tip_node].copy()

    def _pack(self, x, v, q) -> np.ndarray:
        return np.concatenate([x.ravel(), v.ravel(), q.ravel()])

    def _unpack(self, s: np.ndarray):
        n3 = 3 * self.n_nodes
        x = s[:n3].reshape(-1, 3).copy()
        v = s[n3:2 * n3].reshape(-1, 3).copy()
        if s.size == 2 * n3:
            q = np.zeros((len(self.tets), 4))
            q[:, 0] = 1.0
            self._exact_rotations(x, q)
        else:
            q = s[2 * n3:].reshape(-1, 4).copy()
        return x, v, q

    @property
    def state(self) -> np.ndarray:
        return self._pack(self.x, self.v, self.q)

    @state.setter
    def state(self, value) -> None:
        value = np.asarray(value, dtype=float)
        n3 = 3 * self.n_nodes
        if value.ndim != 1 or value.size not in (2 * n3, 2 * n3 + 4 * len(self.tets)):
            raise ValueError(f"trunk state must have {2 * n3} or "
                             f"{2 * n3 + 4 * len(self.tets)} entries, got {value.shape}")
        if not np.all(np.isfinite(value)):
            raise ValueError("trunk state must be finite")
        self.x, self.v, self.q = self._unpack(value)

    @property
    def fe_state(self) -> np.ndarray:
        """The FE phase-space state [x (3N) mm, v (3N) mm/s] (n = 6N), a copy."""
        return np.concatenate([self.x.ravel(), self.v.ravel()])

    # -- matrices for TPWL ------------------------------------------------------------
    def _positions(self, state) -> tuple[np.ndarray, np.ndarray]:
        x, _, q = self._unpack(np.asarray(state, float))
        self._exact_rotations(x, q)
        return x, q

    def mass_matrix(self) -> sparse.csr_matrix:
        """Lumped mass M over the free DOFs [kg] (diagonal)."""
        return sparse.diags(self.m_free).tocsr()

    def tangent_stiffness(self, state=None, u=None) -> sparse.csr_matrix:
        """Consistent tangent K = -d(f + B u)/dx over the free DOFs [mN/mm] at
        ``state`` (default: the current one), including the cable stiffness for
        tensions ``u`` [mN] (default none)."""
        x, q = self._positions(self.state if state is None else state)
        return self._stiffness(x, q, True, None if u is None else np.asarray(u, float))

    def warped_stiffness(self, state=None) -> sparse.csr_matrix:
        """K_w = R K0 R^T over the free DOFs [mN/mm] (the implicit step's matrix)."""
        x, q = self._positions(self.state if state is None else state)
        return self._stiffness(x, q, False)

    def damping_matrix(self, state=None) -> sparse.csr_matrix:
        """Rayleigh damping C = a M + b K_w over the free DOFs [kg/s]."""
        return (self.alpha * self.mass_matrix()
                + self.beta * self.warped_stiffness(state)).tocsr()

    def input_matrix(self, state=None) -> np.ndarray:
        """B(x) = d force / d u over the free DOFs, (n_free, 8) [mN per mN]."""
        x, _ = self._positions(self.state if state is None else state)
        return self.cables.input_matrix(x)[self.n_fixed:].reshape(self.n_free, N_CABLES)

    def force(self, state=None, u=None) -> np.ndarray:
        """Total static force f(x) + f_g + B(x) u over the free DOFs [mN]."""
        x, q = self._positions(self.state if state is None else state)
        u = np.zeros(N_CABLES) if u is None else np.asarray(u, float)
        return self._total_force(x, u, q)[self.n_fixed:].ravel()

    # -- analysis ---------------------------------------------------------------------
    def energy(self) -> float:
        """Kinetic + elastic + gravitational energy [uJ] (gravity zero at z = 0)."""
        q = self.q.copy()
        el = fem.elastic_energy(self.x, self.tets, self.g, self.vol, self.mu, self._lam_t, q)
        f, kv, press, bv = self._f.copy(), self._kv.copy(), self._press.copy(), self._bvec.copy()
        fem.element_pass(self.x, self.x, self.tets, self.g, self.vol, self.mu, self._lam_t,
                         q, -1, 0.0, self._no_ab, 1, 0, self._f, self._kv, False,
                         self._trace, self._hvec)     # the tets' traces at x, rotations q
        el += self._prism(self.x, self.x, q, 0.0, self._no_ab, False)
        el += self._barrier(self.x, self.x, 0.0, self._no_ab, False)
        self._f, self._kv, self._press, self._bvec = f, kv, press, bv
        kin = 0.5 * float(np.sum(self.m_node[:, None] * self.v ** 2))
        return kin + el - float(np.sum(self.f_grav * self.x))

    def min_volume_ratio(self) -> float:
        """Smallest det F over the tets (<= 0: an inverted element)."""
        return float(fem.min_det(self.x, self.tets, self.g))

    def linear_spectrum(self, state=None, k: int = 8, sigma: complex = 0.0):
        """The k eigenvalues [1/s] nearest ``sigma`` of the linearisation
        M x'' + C x' + K x = 0 at ``state`` (default: the rest state), K the
        consistent tangent and C = a M + b K_w; sorted by |Im|, then Re."""
        from scipy.sparse.linalg import eigs
        state = self._rest if state is None else state
        K = self.tangent_stiffness(state)
        C = self.damping_matrix(state)
        minv = sparse.diags(1.0 / self.m_free)
        n = self.n_free
        A = sparse.bmat([[None, sparse.identity(n)], [-minv @ K, -minv @ C]]).tocsc()
        vals = eigs(A.astype(complex), k=k, sigma=sigma, ncv=max(2 * k + 1, 30),
                    return_eigenvectors=False, maxiter=2000)
        return vals[np.lexsort((vals.real, np.abs(vals.imag)))]

    # -- rendering ----------------------------------------------------------------------
    def skeleton(self) -> list[np.ndarray]:
        """Polylines [mm] of the deformed body in the world frame (z up): the
        centreline (layer centres), closed outer rings at the base, every other
        notch neck and the tip, and the 8 cables (L0..L3, S0..S3)."""
        m = self.mesh
        x = self.x
        lines = [x[m.centreline()]]
        for layer in self._ring_layers():
            ring = m.outer_ring(layer)
            lines.append(x[np.append(ring, ring[0])])
        lines.extend(self.cables.polylines(x))
        return lines

    def _ring_layers(self) -> list[int]:
        if not hasattr(self, "_rings"):
            s = self.mesh.layer_s
            from .mesh import notch_centres
            targets = [0.0, *notch_centres()[::2] + 3.45, s[-1]]
            self._rings = sorted({int(np.argmin(np.abs(s - t))) for t in targets})
        return self._rings

"""The SPH soil solver (2D plane strain): particle state, one time step in numba, the run loop.

Equations (Bui et al. 2008, tension positive; ``∇_i W_ij = W'(r) (x_i − x_j) / r``):

* continuity ``dρ_i/dt = Σ_j m_j (v_i − v_j) · ∇_i W_ij``;
* momentum ``dv_i/dt = Σ_j m_j (σ_i/ρ_i² + σ_j/ρ_j² − Π_ij I + (R_i + R_j) f_ij^n) · ∇_i W_ij + g``
  with Monaghan's artificial viscosity ``Π_ij = (−α_Π c̄ μ_ij + β_Π μ_ij²)/ρ̄_ij`` for approaching
  pairs (``μ_ij = h v_ij·x_ij / (r² + 0.01 h²)``) and the artificial stress R of Monaghan (2000) /
  Gray et al. (2001), ``f_ij = W(r_ij)/W(Δp)``;
* velocity gradient ``L_i = Σ_j (m_j/ρ_j) (v_j − v_i) ⊗ ∇_i W_ij``, corrected by the inverse of
  ``Σ_j (m_j/ρ_j) (x_j − x_i) ⊗ ∇_i W_ij`` (Bonet & Lok 1999: exact for linear fields, also at a
  free surface) → strain rate and spin → the Jaumann stress update and the Drucker-Prager return
  (:mod:`model.sph.constitutive`).

Rigid walls and tools are boundary particles (:mod:`model.sph.bodies`). Each step their stress,
velocity and density are extrapolated from the soil around them with the hydrostatic/inertial
correction of Adami, Hu & Adams (2012): ``σ_w = (Σ_f σ_f W_wf − (g − a_w)·Σ_f ρ_f r_wf W_wf I) / Σ_f W_wf``.
A soil particle interacts with a boundary particle only while in contact: the wall's
extrapolated mean stress is compressive, or the particle approaches the body. In contact the
wall's velocity is mirrored across the surface for the soil's strain rate (no penetration, free
tangential slip), the pair force keeps only its compressive normal part (a wall pulls no soil),
and Coulomb friction ``|f_t| ≤ μ f_n`` acts against the 3D slip velocity (stick limited to what
stops the slip in one step). The forces on each body are the reactions of these pair forces:
per unit thickness (N/m) in plane strain.

Neighbours come from a cell-linked list (counting sort, cells of 2h plus a Verlet skin of
0.25 h) and per-particle candidate lists rebuilt when any particle has moved half the skin
(:mod:`model.sph.loops`); every particle loop runs in parallel (numba ``prange``) over all threads. The
time step is ``Δt = C h / (c + |v|_max)`` with the elastic P-wave speed ``c = √((K + 4G/3)/ρ)``
(Courant number C = 0.2 by default), fixed for the run and printed.

Design for 3D: the state is dimension-generic (positions ``(n, dim)``, stress always six
components with ``σ_zz`` carried in plane strain, the constitutive update and the kernels take
the dimension); only the neighbour loops here are written out for two dimensions.

References
----------
.. [1] Bui, H. H., Fukagawa, R., Sako, K. and Ohno, S. (2008). Lagrangian meshfree particles method
       (SPH) for large deformation and failure flows of geomaterial using elastic-plastic soil
       constitutive model. Int. J. Numer. Anal. Meth. Geomech. 32, 1537-1570 (eqs. for continuity,
       momentum, strain rate, spin; artificial viscosity and stress).
.. [2] Monaghan, J. J. (1992). Smoothed particle hydrodynamics. Annual Review of Astronomy and
       Astrophysics 30, 543-574 (artificial viscosity).
.. [3] Monaghan, J. J. (2000). SPH without a tensile instability. Journal of Computational Physics
       159, 290-311; Gray, J. P., Monaghan, J. J. and Swift, R. P. (2001). SPH elastic dynamics.
       CMAME 190, 6641-6662 (artificial stress; their ε = 0.3, n = 4 are the defaults here: Bui et al.'s
       ε = 0.5, n = 2.55 let a perturbed elastic block drift into tension with h = 1.2 Δp).
.. [4] Adami, S., Hu, X. Y. and Adams, N. A. (2012). A generalized wall boundary condition for
       smoothed particle hydrodynamics. Journal of Computational Physics 231, 7057-7075.
.. [5] Bonet, J. and Lok, T.-S. L. (1999). Variational and momentum preservation aspects of smooth
       particle hydrodynamic formulations. CMAME 180, 97-115 (the kernel gradient correction of
       the velocity gradient).
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numba
import numpy as np

from fieldlog.errors import ModelError
from model.sph import kernels, loops
from model.sph.bodies import Body
from model.sph.constitutive import artificial_stress_2d

SKIN = 0.25             # Verlet skin of the neighbour lists, in units of h
PARALLEL_MIN = 2000     # below this many soil particles a step is too short to share between threads


_RUN_LOCK = threading.RLock()   # one SPH run at a time per process (the workqueue layer is not re-entrant)


class _threads:
    """Run with ``k`` numba threads (None: all of them, or one for small problems), then restore;
    holds the process's run lock meanwhile, so runs from several Python threads take turns."""

    def __init__(self, k: int | None, n: int):
        self.k = k if k is not None else (numba.config.NUMBA_NUM_THREADS if n >= PARALLEL_MIN else 1)
        self.k = max(1, min(int(self.k), numba.config.NUMBA_NUM_THREADS))

    def __enter__(self) -> int:
        _RUN_LOCK.acquire()
        self.old = numba.get_num_threads()
        numba.set_num_threads(self.k)
        return self.k

    def __exit__(self, *exc: Any) -> None:
        numba.set_num_threads(self.old)
        _RUN_LOCK.release()


@dataclass
class Numerics:
    """Numerical parameters (defaults after Bui et al. 2008 where they give one)."""

    h_factor: float = 1.2            # h / Δp
    kernel: str = "cubic"            # or "wendland"
    cfl: float = 0.2                 # Δt = cfl · h / (c + |v|max)
    viscosity_alpha: float = 0.1     # Monaghan α_Π
    viscosity_beta: float = 0.1      # Monaghan β_Π
    artificial_stress: float = 0.3   # ε of R = −ε σ/ρ² in tension (Gray et al. 2001)
    artificial_stress_n: float = 4.0 # exponent n of f = W(r)/W(Δp) (Gray et al. 2001)
    gravity_m_s2: float = 9.80665

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


@dataclass
class Particles:
    """The state of an SPH soil model (soil particles and the boundary particles of the bodies)."""

    dx: float                       # lattice spacing Δp (m)
    x: np.ndarray                   # (n, 2) positions (m)
    v: np.ndarray                   # (n, 2) velocities (m/s)
    rho: np.ndarray                 # (n,) density (kg/m³)
    mass: np.ndarray                # (n,) mass per unit thickness (kg/m)
    stress: np.ndarray              # (n, 6) Cauchy stress (Pa), tension positive
    eps_p: np.ndarray               # (n,) equivalent plastic strain
    layer: np.ndarray               # (n,) layer index
    layer_params: np.ndarray        # (n_layers, 7): K, G, α_φ, α_ψ, k_c, c_wave, μ_tool
    bodies: list[Body]
    xb0: np.ndarray                 # (nb, 2) boundary particles at the bodies' reference positions
    body_of: np.ndarray             # (nb,) body index of each boundary particle
    rho_ref: float                  # density given to boundary particles with no soil nearby
    numerics: Numerics = field(default_factory=Numerics)
    domain: tuple[float, float, float, float] = (0.0, 1.0, 0.0, 1.0)   # x0, x1, y0, y1 for the cell grid
    t: float = 0.0
    info: dict[str, Any] = field(default_factory=dict)
    ids: np.ndarray | None = None   # (n,) each particle's original index (the solver reorders them by cell)

    def __post_init__(self) -> None:
        if self.ids is None:
            self.ids = np.arange(len(self.x), dtype=np.int64)

    @property
    def n(self) -> int:
        return len(self.x)

    @property
    def h(self) -> float:
        return self.numerics.h_factor * self.dx

    def wave_speed(self) -> float:
        return float(np.max(self.layer_params[:, 5]))

    def time_step(self, v_max: float = 0.0) -> float:
        """Δt = C h / (c + v_max) (the CFL condition with the elastic wave speed)."""
        return self.numerics.cfl * self.h / (self.wave_speed() + v_max)


@dataclass
class Snapshot:
    """Particle fields at one time (for rerun and plots)."""

    t: float
    x: np.ndarray
    v: np.ndarray
    stress: np.ndarray
    eps_p: np.ndarray
    layer: np.ndarray
    xb: np.ndarray
    body_of: np.ndarray


@dataclass
class RunResult:
    """What a run produces: the force time series on each body, snapshots, timing."""

    t: np.ndarray                       # (k,) output times (s)
    forces: np.ndarray                  # (k, n_bodies, 3) mean force on each body over each output interval (N/m)
    body_names: list[str]
    dt: float
    steps: int
    wall_s: float
    particles: int
    snapshots: list[Snapshot] = field(default_factory=list)
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def particle_steps_per_s(self) -> float:
        return self.particles * self.steps / self.wall_s if self.wall_s > 0 else math.inf

    def force(self, body: str | int) -> np.ndarray:
        """(k, 3) force time series of one body (N per metre of thickness)."""
        k = body if isinstance(body, int) else self.body_names.index(body)
        return self.forces[:, k, :]


# ================================================================================================
# the run loop
# ================================================================================================
def body_arrays(bodies: Sequence[Body]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rectangles of all bodies (k, 7: cx, cy, hw, hh, angle, cos, sin), their start index per body (nb + 1),
    friction per body (−1: the soil's δ)."""
    rows, startb, mu = [], [0], []
    for b in bodies:
        rows += [r.as_row() + [math.cos(r.angle), math.sin(r.angle)] for r in b.rects]
        startb.append(len(rows))
        mu.append(-1.0 if b.friction is None else float(b.friction))
    return (np.asarray(rows, dtype=float).reshape(-1, 7), np.asarray(startb, dtype=np.int64),
            np.asarray(mu, dtype=float))


def aligned_zeros(shape: tuple[int, ...], dtype: Any = float, align: int = 64) -> np.ndarray:
    """A C-contiguous zero array whose data starts on an ``align``-byte boundary (a cache line)."""
    itemsize = np.dtype(dtype).itemsize
    size = int(np.prod(shape))
    buf = np.zeros(size + align // itemsize, dtype=dtype)
    off = (-buf.ctypes.data % align) // itemsize
    return buf[off:off + size].reshape(shape)


class Stepper:
    """The compiled time loop over one :class:`Particles` state (work arrays kept between calls)."""

    def __init__(self, p: Particles, dt: float):
        self.p = p
        self.dt = float(dt)
        nm = p.numerics
        self.kind = kernels.kind_code(nm.kernel)
        n, nb = p.n, len(p.xb0)
        self.n = n
        for name in ("v", "rho", "mass", "stress", "eps_p"):
            setattr(p, name, np.ascontiguousarray(getattr(p, name), dtype=float))
        p.layer = np.ascontiguousarray(p.layer, dtype=np.int64)
        p.ids = np.ascontiguousarray(p.ids, dtype=np.int64)
        self.xa = np.ascontiguousarray(np.concatenate([p.x, p.xb0]).astype(float))
        self.xb0 = np.ascontiguousarray(p.xb0, dtype=float)
        self.body_of = np.ascontiguousarray(p.body_of, dtype=np.int64)
        self.rects, self.rect_start, self.body_mu = body_arrays(p.bodies)
        nbody = len(p.bodies)
        x0, x1, y0, y1 = p.domain
        self.skin = SKIN * p.h
        cell = 2.0 * p.h + self.skin   # lists built at 2h + skin stay valid until a particle moves skin/2
        pad = 2 * cell
        self.x0, self.y0 = x0 - pad, y0 - pad
        self.ncx = int(math.ceil((x1 - x0 + 2 * pad) / cell)) + 1
        self.ncy = int(math.ceil((y1 - y0 + 2 * pad) / cell)) + 1
        self.cell = cell
        ntot = n + nb
        self.cell_of = np.empty(ntot, dtype=np.int64)
        self.start = np.empty(self.ncx * self.ncy + 1, dtype=np.int64)
        self.order = np.empty(ntot, dtype=np.int64)
        self.sb = np.zeros((nb, 6))
        self.vb = np.zeros((nb, 2))
        self.rhob = np.full(nb, p.rho_ref)
        self.rb = np.zeros((nb, 3))
        self.active = np.zeros(nb, dtype=np.bool_)
        self.rs = np.zeros((n, 3))
        self.drho = np.zeros(n)
        self.react = np.zeros((n, nbody, 3))
        self.capb = np.zeros((n, nbody))
        self.touch = np.zeros(n, dtype=np.bool_)
        # the pair passes' accumulators, one per block of particles: as many blocks as numba may have
        # threads, whatever number a run uses, so the sums (and the state) do not depend on it
        nblk = max(1, int(numba.config.NUMBA_NUM_THREADS))
        self.acc_r = aligned_zeros((nblk, n, loops.N_ACC))
        self.acc_f = aligned_zeros((nblk, n, 2))
        self.nrm = np.zeros((n, nbody, 2))
        self.fstep = np.zeros((nbody, 3))
        self.pk = aligned_zeros((n, 8))     # rows of 64 bytes on cache-line boundaries
        self.pa = aligned_zeros((n, 8))
        self.stats = np.zeros(4, dtype=np.int64)
        self._alloc_neighbours(48)
        self.vl = np.zeros((n, 64), dtype=np.int32)
        self.vl_n = np.zeros(n, dtype=np.int64)
        self.xref = np.full_like(self.xa, np.inf)
        prm = np.zeros(loops.N_PARAMS)
        h = p.h
        prm[loops.P_H], prm[loops.P_DX], prm[loops.P_DT] = h, p.dx, self.dt
        prm[loops.P_GX], prm[loops.P_GY] = 0.0, -nm.gravity_m_s2
        prm[loops.P_AV_A], prm[loops.P_AV_B] = nm.viscosity_alpha, nm.viscosity_beta
        prm[loops.P_AS_EPS], prm[loops.P_AS_N] = nm.artificial_stress, nm.artificial_stress_n
        prm[loops.P_WDP] = float(kernels.kernel(np.array([p.dx]), h, nm.kernel, 2)[0])
        prm[loops.P_CELL], prm[loops.P_X0], prm[loops.P_Y0] = cell, self.x0, self.y0
        prm[loops.P_VOLB], prm[loops.P_RHOB] = p.dx * p.dx, p.rho_ref
        prm[loops.P_SKIN] = self.skin
        self.prm = prm
        for i in range(n):    # the artificial stress of the initial state
            self.rs[i] = artificial_stress_2d(p.stress[i, 0], p.stress[i, 1], p.stress[i, 3], p.rho[i],
                                              prm[loops.P_AS_EPS])

    def _alloc_neighbours(self, cap: int) -> None:
        n = self.n
        # single precision halves the list's memory traffic; a pair's i->j and j->i gradients still
        # round to exact negatives, so momentum stays conserved to round-off
        self.nbr = np.zeros((n, cap), dtype=np.int32)
        self.nbr_n = np.zeros(n, dtype=np.int64)
        self.nbr_d = aligned_zeros((n, cap, 4), np.float32)   # ∇W (x, y), f^n, Π: one record per pair

    @property
    def rebuilds(self) -> int:
        return int(self.stats[0])

    @property
    def overflows(self) -> int:
        return int(self.stats[2])

    def advance(self, k0: int, k1: int, disp: np.ndarray, vel: np.ndarray, acc: np.ndarray, fout: np.ndarray,
                out_every: int, damping: float = 0.0) -> None:
        """Steps k0..k1 of the kinematics arrays ((nsteps, nbody, 3) each); forces averaged into ``fout``."""
        p = self.p
        self.prm[loops.P_DAMP] = damping
        k = k0
        while k < k1:
            self.stats[1] = 0
            k = loops.advance(k, k1, self.n, self.xa, self.xb0, self.body_of, p.v, p.rho, p.mass, p.stress, p.eps_p,
                              self.rs, p.layer, p.layer_params, p.ids, disp, vel, acc, self.prm, self.kind,
                              self.rects, self.rect_start, self.body_mu, self.cell_of, self.start, self.order,
                              self.ncx, self.ncy, self.vl, self.vl_n, self.xref, self.nbr, self.nbr_n, self.nbr_d,
                              self.nrm, self.drho, self.sb, self.vb, self.rhob,
                              self.rb, self.active, self.react, self.capb, self.touch, self.pk, self.pa,
                              self.acc_r, self.acc_f, self.fstep, fout, out_every, self.stats,
                              numba.get_num_threads())
            if self.stats[1]:       # the candidate lists need more room: enlarge and go on
                self.vl = np.zeros((self.n, int(self.vl_n.max() * 1.5) + 8), dtype=np.int32)
            if self.stats[3] > self.nbr.shape[1]:   # a crowded particle lost neighbours in one step
                self._alloc_neighbours(int(self.stats[3] * 1.5) + 8)

    def soil_positions(self) -> np.ndarray:
        return self.xa[: self.n]

    def boundary_positions(self) -> np.ndarray:
        return self.xa[self.n:]

    def sync(self) -> None:
        """Write the soil state back into the particles, in their original order."""
        p, n = self.p, self.n
        inv = np.argsort(p.ids, kind="stable")
        self.xa[:n] = self.xa[:n][inv]
        for name in ("v", "rho", "mass", "stress", "eps_p", "layer", "ids"):
            setattr(p, name, np.ascontiguousarray(getattr(p, name)[inv]))
        self.rs = np.ascontiguousarray(self.rs[inv])
        p.x = self.xa[:n].copy()
        self.xref[:] = np.inf      # renumbered: the lists must be rebuilt before the next step


def _snapshot(p: Particles, t: float, xb: np.ndarray, xs: np.ndarray | None = None) -> Snapshot:
    """The particle fields in their original order (``xs``: the current soil positions if not p.x)."""
    inv = np.argsort(p.ids, kind="stable")
    x = p.x if xs is None else xs
    return Snapshot(t, x[inv].copy(), p.v[inv].copy(), p.stress[inv].copy(), p.eps_p[inv].copy(), p.layer[inv].copy(),
                    xb.copy(), p.body_of.copy())


def settle(p: Particles, duration_s: float, *, damping: float = 0.02, log: Callable[[str], None] | None = None,
           threads: int | None = None) -> int:
    """Let the soil find its discrete equilibrium under gravity with the bodies at rest (velocity damping).

    The K0 stresses of the initial state are the continuum equilibrium; the particle
    discretisation (truncated kernels at the free surface, the walls) is slightly off it. A short
    damped phase (``v ← (1 − damping) v`` per step) removes the resulting oscillation before the
    run; the time is not counted. Returns the number of steps taken.
    """
    if duration_s <= 0:
        return 0
    dt = p.time_step(0.0)
    st = Stepper(p, dt)
    nbody = len(p.bodies)
    k = int(math.ceil(duration_s / dt))
    z = np.zeros((k, nbody, 3))
    with _threads(threads, p.n):
        st.advance(0, k, z, z, z, np.zeros((0, nbody, 3)), 1, damping)
    st.sync()
    p.v[:] = 0.0
    if log:
        log(f"settled {k} steps ({duration_s:.3g} s, damping {damping:g}/step)")
    return k


def run(p: Particles, t_end: float, *, output_dt: float = 5e-4, snapshot_dt: float | None = None,
        v_max: float | None = None, dt: float | None = None, progress: Callable[[float, float], None] | None = None,
        log: Callable[[str], None] | None = print, threads: int | None = None) -> RunResult:
    """Advance ``p`` from its time to ``t_end`` with the bodies' prescribed motions.

    Parameters
    ----------
    p : Particles
    t_end : float
        End time (s); the bodies' motions are evaluated at absolute time ``p.t``.
    output_dt : float
        Interval of the force output (s): each output value is the mean over its interval (the
        steps' forces averaged, so vibration up to the output Nyquist is kept without aliasing).
    snapshot_dt : float, optional
        Interval of particle snapshots (for rerun and plots); none if ``None``.
    v_max : float, optional
        Largest particle speed expected (m/s) for the CFL; default the bodies' largest speed plus
        √(2 g H) of the domain height.
    dt : float, optional
        Force a time step (s) instead of the CFL one.
    progress : callable(t, t_end), optional
    log : callable(str), optional
        Where the time step and the summary are printed (``print``; ``None`` for silence).
    threads : int, optional
        numba threads; default all of them (``numba.set_num_threads`` caps it), or one below
        :data:`PARALLEL_MIN` soil particles, where the threads' start-up costs more than it saves.
    """
    with _threads(threads, p.n) as k_threads:
        return _run(p, t_end, output_dt, snapshot_dt, v_max, dt, progress, log, k_threads)


def _run(p: Particles, t_end: float, output_dt: float, snapshot_dt: float | None, v_max: float | None,
         dt: float | None, progress: Callable[[float, float], None] | None, log: Callable[[str], None] | None,
         k_threads: int) -> RunResult:
    nbody = len(p.bodies)
    if t_end <= p.t:
        raise ModelError(f"end time {t_end} s is not after the current time {p.t} s", where="t_end")
    if v_max is None:
        tt = np.linspace(p.t, t_end, 2001)
        vb = max([float(np.max(np.linalg.norm(b.motion.kinematics(tt)[1], axis=1))) for b in p.bodies] + [0.0])
        v_max = vb + math.sqrt(2 * p.numerics.gravity_m_s2 * (p.domain[3] - p.domain[2]))
    c = p.wave_speed()
    dt_cfl = p.time_step(v_max)
    dt = dt_cfl if dt is None else float(dt)
    nsteps = int(math.ceil((t_end - p.t) / dt - 1e-9))
    if log:
        log(f"time step {dt:.4g} s: CFL {p.numerics.cfl:g} × h {p.h * 1e3:.3g} mm / (c {c:.4g} m/s + v {v_max:.3g} m/s)"
            f"; {nsteps} steps for {t_end - p.t:.4g} s, {p.n} soil + {len(p.xb0)} boundary particles")
    tk = p.t + dt * np.arange(nsteps)
    disp = np.zeros((nsteps, nbody, 3))
    vel = np.zeros((nsteps, nbody, 3))
    acc = np.zeros((nsteps, nbody, 3))
    for b, body in enumerate(p.bodies):
        disp[:, b], vel[:, b], acc[:, b] = body.motion.kinematics(tk)
    st = Stepper(p, dt)
    out_every = max(1, int(round(output_dt / dt)))
    nout = nsteps // out_every
    t_out = p.t + dt * (out_every * (np.arange(nout) + 0.5))
    f_out = np.zeros((nout, nbody, 3))
    snaps: list[Snapshot] = []
    snap_every = None if not snapshot_dt else max(1, int(round(snapshot_dt / dt)))
    if snap_every:
        snaps.append(_snapshot(p, p.t, st.boundary_positions()))
    chunk = snap_every or max(1, min(nsteps, 200))
    t0 = time.perf_counter()
    k = 0
    while k < nsteps:
        k1 = min(nsteps, k + chunk)
        st.advance(k, k1, disp, vel, acc, f_out, out_every)
        k = k1
        if snap_every and k % snap_every == 0:
            snaps.append(_snapshot(p, p.t + dt * k, st.boundary_positions(), st.soil_positions()))
        if progress is not None:
            progress(p.t + dt * k, t_end)
        if not np.isfinite(p.v[:64]).all():
            raise ModelError(f"the solution diverged before t = {p.t + dt * k:.4g} s (non-finite velocities); "
                             "reduce the CFL number or check the material", where="cfl")
    wall = time.perf_counter() - t0
    st.sync()
    p.t = p.t + dt * nsteps
    if not np.isfinite(p.x).all():
        raise ModelError("the solution diverged (non-finite positions); reduce the CFL number", where="cfl")
    res = RunResult(t_out, f_out, [b.name for b in p.bodies], dt, nsteps, wall, p.n, snaps,
                    {"cfl_dt_s": dt_cfl, "wave_speed_m_s": c, "v_max_m_s": v_max, "h_m": p.h, "dx_m": p.dx,
                     "threads": k_threads, "neighbour_overflows": st.overflows,
                     "list_rebuilds": st.rebuilds})
    if log:
        log(f"{nsteps} steps in {wall:.2f} s: {res.particle_steps_per_s / 1e6:.3g} M particle-steps/s "
            f"on {k_threads} thread{'s' if k_threads > 1 else ''}")
    return res


__all__ = ["Numerics", "Particles", "Snapshot", "RunResult", "Stepper", "settle", "run", "body_arrays", "SKIN"]

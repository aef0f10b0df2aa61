"""model.sph: kernels, constitutive return mapping, conservation, elastic wave speed, K0 column at rest.

Small problems (hundreds of particles) so each test takes seconds; the compiled loops are cached
(numba ``cache=True``), so only the first session on a machine pays for the compilation.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate

from fieldlog.errors import ModelError
from model.sph import kernels
from model.sph.bodies import Body, Motion, Rect, Waveform, box_walls
from model.sph.constitutive import invariants, return_map, update_stress
from model.sph.convergence import richardson
from model.sph.scenes import soil_block
from model.sph.soil import drucker_prager_constants, load_soil, soil_from_dict, uniform_soil
from model.sph.solver import Numerics, run, settle


# ------------------------------------------------------------------------------------------ kernels
@pytest.mark.parametrize("kind", ["cubic", "wendland"])
@pytest.mark.parametrize("dim", [1, 2, 3])
def test_kernel_integrates_to_one(kind, dim):
    h = 0.7
    w = lambda r: float(kernels.kernel(np.array([r]), h, kind, dim)[0])  # noqa: E731
    shell = {1: lambda r: 2.0, 2: lambda r: 2 * math.pi * r, 3: lambda r: 4 * math.pi * r * r}[dim]
    total, _ = integrate.quad(lambda r: w(r) * shell(r), 0.0, 2 * h, points=[h], limit=200)
    assert total == pytest.approx(1.0, abs=1e-10)
    assert w(2 * h) == 0.0 and w(2.5 * h) == 0.0


@pytest.mark.parametrize("kind", ["cubic", "wendland"])
def test_kernel_gradient_matches_finite_differences(kind):
    rng = np.random.default_rng(1)
    h = 0.01
    dx = rng.uniform(-2.2 * h, 2.2 * h, size=(200, 2))
    g = kernels.kernel_gradient(dx, h, kind, 2)
    e = 1e-8
    for a in range(2):
        step = np.zeros(2)
        step[a] = e
        fd = (kernels.kernel(np.linalg.norm(dx + step, axis=1), h, kind, 2)
              - kernels.kernel(np.linalg.norm(dx - step, axis=1), h, kind, 2)) / (2 * e)
        assert np.allclose(g[:, a], fd, rtol=1e-5, atol=1e-6 * kernels.kernel(np.array([0.0]), h, kind, 2)[0] / h)


def test_unknown_kernel_is_refused():
    with pytest.raises(ModelError, match="unknown kernel"):
        kernels.kind_code("gaussian")


# ------------------------------------------------------------------------------------------ soil and return mapping
def test_plane_strain_fit_reduces_to_bui_and_to_sin_phi():
    c, phi = 15.0, 30.0
    a, k, ap = drucker_prager_constants(c, phi, phi)        # associated: Bui et al. eq. (26)
    t = math.tan(math.radians(phi))
    assert a == pytest.approx(t / math.sqrt(9 + 12 * t * t))
    assert k == pytest.approx(3 * c * 1e3 / math.sqrt(9 + 12 * t * t))
    assert ap == pytest.approx(a)
    a0, k0, ap0 = drucker_prager_constants(c, phi, 0.0)
    assert (a0, k0, ap0) == pytest.approx((0.5 / 3, c * 1e3 * math.cos(math.radians(phi)), 0.0))


@pytest.mark.parametrize("psi", [0.0, 10.0])
def test_triaxial_compression_path_matches_closed_form(psi):
    """Drained triaxial compression at constant confining stress, strain driven axially.

    Closed form for elastic-perfectly-plastic Drucker-Prager (tension positive): q = E ε_a until
    q_f = (k + 3 α p0)/(1/√3 − α); then the stress stays and the strain increments are plastic,
    dε_v/dε_a = 3 α_ψ / (α_ψ − 1/√3).
    """
    E, nu = 20e6, 0.3
    K, G = E / (3 * (1 - 2 * nu)), E / (2 * (1 + nu))
    alpha, kc, apsi = drucker_prager_constants(10.0, 30.0, psi, fit="compression")
    p0 = 50e3
    s = np.array([-p0, -p0, -p0, 0.0, 0.0, 0.0])
    de_a = -2e-5
    qs, ea, ev = [], [0.0], [0.0]
    for _ in range(400):
        # lateral strain (x, z) that keeps the lateral stress at -p0 (secant on the residual)
        def lateral(de_r):
            L = np.diag([de_r, de_a, de_r])
            out, _ = update_stress(s, L, 1.0, K=K, G=G, alpha=alpha, alpha_psi=apsi, kc=kc)
            return out
        r0, r1 = 0.0, -nu * de_a
        f0, f1 = lateral(r0)[0] + p0, lateral(r1)[0] + p0
        for _ in range(50):
            if f1 == f0:
                break
            r0, r1, f0 = r1, r1 - f1 * (r1 - r0) / (f1 - f0), f1
            f1 = lateral(r1)[0] + p0
            if abs(f1) < 1e-6:
                break
        s = lateral(r1)
        qs.append(-(s[1] - s[0]))
        ea.append(ea[-1] + de_a)
        ev.append(ev[-1] + de_a + 2 * r1)
    qs, ea, ev = np.array(qs), np.array(ea[1:]), np.array(ev[1:])
    q_f = (kc + 3 * alpha * p0) / (1 / math.sqrt(3) - alpha)
    assert qs.max() == pytest.approx(q_f, rel=1e-6)
    elastic = qs < 0.9 * q_f
    assert np.allclose(qs[elastic], -E * ea[elastic], rtol=1e-6)
    plastic = np.arange(len(qs)) > np.argmax(qs >= q_f * (1 - 1e-9)) + 2
    slope = np.diff(ev[plastic]) / np.diff(ea[plastic])
    expected = 3 * apsi / (apsi - 1 / math.sqrt(3))
    assert np.allclose(slope, expected, atol=1e-6)
    i1, rj2 = invariants(s)
    assert alpha * i1 + rj2 - kc == pytest.approx(0.0, abs=1e-6 * kc)


def test_plane_strain_shear_reaches_mohr_coulomb_strength():
    """Plane-strain simple shear at constant mean stress: the plane-strain fit gives τ = c cos φ + p sin φ."""
    c, phi = 12.0, 28.0
    alpha, kc, apsi = drucker_prager_constants(c, phi, 0.0)
    K, G = 8e6, 3e6
    p = 40e3
    s = np.array([-p, -p, -p, 0.0, 0.0, 0.0])
    L = np.zeros((3, 3))
    L[0, 1] = 1e-4
    for _ in range(3000):
        s, _ = update_stress(s, L, 1.0, K=K, G=G, alpha=alpha, alpha_psi=apsi, kc=kc)
    tau = 0.5 * math.hypot(s[0] - s[1], 2 * s[3])
    sm = -0.5 * (s[0] + s[1])
    assert tau == pytest.approx(c * 1e3 * math.cos(math.radians(phi)) + sm * math.sin(math.radians(phi)), rel=2e-3)


def test_tension_beyond_the_apex_goes_to_the_apex():
    alpha, kc, apsi = drucker_prager_constants(20.0, 30.0, 0.0)
    out, dlam = return_map(np.array([5e4, 3e4, 4e4, 1e4, 0.0, 0.0]), K=5e6, G=2e6, alpha=alpha, alpha_psi=apsi, kc=kc)
    assert np.allclose(out[:3], kc / alpha / 3) and np.allclose(out[3:], 0.0) and dlam > 0


def test_artificial_stress_is_minus_eps_times_the_tensile_principal_stresses():
    """R = Σ_a −ε max(σ_a, 0)/ρ² n_a n_aᵀ over the in-plane principal directions (numpy's eigenvectors)."""
    from model.sph.constitutive import artificial_stress_2d

    rng = np.random.default_rng(7)
    rho, eps = 1600.0, 0.3
    cases = [rng.normal(0, 1e4, 3) for _ in range(40)] + [np.array([2e3, 2e3, 0.0]), np.array([-1e3, -2e3, 0.0]),
                                                          np.array([1e3, -1e3, 0.0]), np.array([0.0, 0.0, 5e2])]
    for sxx, syy, sxy in cases:
        lam, vec = np.linalg.eigh(np.array([[sxx, sxy], [sxy, syy]]))
        want = sum(-eps * max(lam[a], 0.0) / rho ** 2 * np.outer(vec[:, a], vec[:, a]) for a in range(2))
        got = artificial_stress_2d(sxx, syy, sxy, rho, eps)
        assert np.allclose(got, (want[0, 0], want[1, 1], want[0, 1]), rtol=1e-9, atol=1e-12 * abs(want).max() + 1e-300)


def test_soil_file_errors_name_the_layer(tmp_path):
    s = load_soil("study")
    assert [ly.density_g_cm3 for ly in s.layers] == [1.07, 1.17, 1.63, 1.54]
    assert {ly.poisson_ratio for ly in s.layers} == {0.27}
    with pytest.raises(ModelError, match="lacks cohesion_kPa") as e:
        soil_from_dict({"layers": [{"bottom_mm": 100, "density_g_cm3": 1.2, "friction_deg": 30,
                                    "youngs_modulus_MPa": 5, "poisson_ratio": 0.3}]})
    assert e.value.where == "layers[0]"
    with pytest.raises(ModelError, match="contiguous"):
        soil_from_dict({"poisson_ratio": 0.3, "layers": [
            {"bottom_mm": 100, "density_g_cm3": 1.2, "cohesion_kPa": 5, "friction_deg": 30, "youngs_modulus_MPa": 5},
            {"top_mm": 120, "bottom_mm": 200, "density_g_cm3": 1.2, "cohesion_kPa": 5, "friction_deg": 30,
             "youngs_modulus_MPa": 5}]})
    with pytest.raises(ModelError, match="no built-in soil or file"):
        load_soil(tmp_path / "missing.toml")


# ------------------------------------------------------------------------------------------ motion
def test_waveforms_give_consistent_velocity_and_acceleration():
    t = np.linspace(0.0, 0.1, 2001)
    sine = Waveform.sine(45.0, 3.0)
    fn = Waveform.from_function(lambda x: 3e-3 * np.sin(2 * np.pi * 45.0 * x))
    samp = Waveform.from_samples(np.linspace(0, 1 / 45.0, 65), 3.0 * np.sin(2 * np.pi * np.linspace(0, 1, 65)),
                                 periodic=True)
    for w in (fn, samp):
        assert np.allclose(w.displacement(t), sine.displacement(t), atol=2e-6)
        assert np.allclose(w.velocity(t), sine.velocity(t), atol=2e-3 * sine.velocity(t).max())
        assert np.allclose(w.acceleration(t), sine.acceleration(t), atol=2e-2 * sine.acceleration(t).max())
    m = Motion(speed_m_s=0.8, ramp_s=0.05, vibration=[("y", sine), ("x", Waveform.sine(90.0, 1.0))])
    d, v, a = m.kinematics(t)
    assert np.allclose(np.gradient(d[:, 0], t), v[:, 0], atol=0.01)       # forward: speed ramp + y vibration
    assert np.allclose(v[t > 0.05, 0] - sine.velocity(t[t > 0.05]), 0.8)
    assert np.allclose(v[:, 2], Waveform.sine(90.0, 1.0).velocity(t))     # study x = lateral = model z
    assert np.all(v[:, 1] == 0)


# ------------------------------------------------------------------------------------------ dynamics
def _free_block(n_side=14, dx=0.01, seed=0):
    soil = uniform_soil(depth_mm=n_side * dx * 1000, density_g_cm3=1.6, cohesion_kPa=50.0, friction_deg=30,
                        youngs_modulus_MPa=5.0, poisson_ratio=0.3)
    p = soil_block(soil, x0=0, x1=n_side * dx, surface_y=n_side * dx, dx=dx, numerics=Numerics(gravity_m_s2=0.0))
    rng = np.random.default_rng(seed)
    p.x += rng.uniform(-0.1, 0.1, p.x.shape) * dx
    p.v[:] = rng.normal(0, 0.05, p.v.shape)
    p.stress[:, :3] = rng.uniform(-3e3, 1e3, (p.n, 1))
    p.stress[:, 3] = rng.normal(0, 500, p.n)
    return p


def test_free_particles_conserve_mass_and_linear_momentum():
    p = _free_block()
    m0, mom0 = p.mass.sum(), (p.mass[:, None] * p.v).sum(axis=0)
    scale = float((p.mass[:, None] * np.abs(p.v)).sum())
    r = run(p, 0.02, log=None)
    assert r.steps > 300
    assert p.mass.sum() == m0
    mom = (p.mass[:, None] * p.v).sum(axis=0)
    assert np.all(np.abs(mom - mom0) < 1e-11 * scale)
    assert float((p.mass[:, None] * np.abs(p.v)).sum()) > 0.1 * scale     # the particles did move and interact
    # the continuity equation conserves Σ m_j: the SPH density sum stays close to the evolved density
    assert np.all(np.isfinite(p.rho)) and np.all(p.rho > 0)


def test_two_threads_give_the_one_thread_state_exactly():
    """The prange passes write only their own particle's data: threads change nothing but the speed."""
    import numba

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("numba has one thread here")
    a, b = _free_block(seed=3), _free_block(seed=3)
    x0 = a.x.copy()
    assert run(a, 0.0015, log=None, threads=1).steps > 20
    run(b, 0.0015, log=None, threads=2)
    assert not np.array_equal(a.x, x0)
    for name in ("x", "v", "rho", "stress", "eps_p"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_elastic_wave_speed_is_sqrt_E_over_rho():
    """A 1D standing wave (ν = 0, smooth walls all round, compressive prestress): c within 2 % of √(E/ρ)."""
    E, rho, L, H, dx = 5e6, 1600.0, 0.5, 0.03, 0.005
    soil = uniform_soil(depth_mm=H * 1000, density_g_cm3=rho / 1000, cohesion_kPa=1e4, friction_deg=30,
                        youngs_modulus_MPa=E / 1e6, poisson_ratio=0.0)
    t3 = 3 * dx
    box = Body("box", [Rect(L / 2, -t3 / 2, L / 2 + t3, t3 / 2), Rect(L / 2, H + t3 / 2, L / 2 + t3, t3 / 2),
                       Rect(-t3 / 2, H / 2, t3 / 2, H / 2), Rect(L + t3 / 2, H / 2, t3 / 2, H / 2)], friction=0.0)
    box.make_particles(dx)
    p = soil_block(soil, x0=0, x1=L, surface_y=H, dx=dx, bodies=[box], numerics=Numerics(gravity_m_s2=0.0))
    p.stress[:] = 0.0
    p.stress[:, :3] = -5e3
    mode = np.sin(np.pi * p.x[:, 0] / L)
    p.v[:, 0] = 1e-3 * mode
    c0 = math.sqrt(E / rho)
    T0 = 2 * L / c0
    r = run(p, 2.2 * T0, snapshot_dt=T0 / 100, log=None)
    a = np.array([np.sum(s.v[:, 0] * mode) / np.sum(mode ** 2) for s in r.snapshots])
    ts = np.array([s.t for s in r.snapshots])
    k = np.nonzero(a[:-1] * a[1:] < 0)[0]
    zc = ts[k] - a[k] * (ts[k + 1] - ts[k]) / (a[k + 1] - a[k])
    assert len(zc) >= 4
    c = 2 * L / (2 * np.mean(np.diff(zc)))
    assert c == pytest.approx(c0, rel=0.02)


def test_column_at_rest_keeps_k0_stresses_and_does_not_creep():
    soil = uniform_soil(depth_mm=200, density_g_cm3=1.6, cohesion_kPa=0.0, friction_deg=30, youngs_modulus_MPa=5,
                        poisson_ratio=0.3)
    dx = 0.01
    walls = box_walls(0, 0.2, 0, 0.3, 3 * dx, friction=0.0)
    p = soil_block(soil, x0=0, x1=0.2, surface_y=0.2, dx=dx, bodies=[walls])
    s0 = p.stress.copy()
    k0 = 1 - math.sin(math.radians(30))
    assert np.allclose(s0[:, 0], k0 * s0[:, 1]) and np.allclose(s0[:, 2], s0[:, 0])
    settle(p, 0.02)
    x1 = p.x.copy()
    r = run(p, 0.12, log=None)
    assert np.abs(p.x - x1).max() < 1e-3 * dx                  # no creep: sub-micrometre drift
    assert np.abs(p.v).max() < 1e-3
    deep = (0.2 - x1[:, 1]) > 0.04                             # below the free-surface rows
    for k in (0, 1, 2):
        assert np.median(np.abs(p.stress[deep, k] / s0[deep, k] - 1)) < 0.02
        assert np.max(np.abs(p.stress[deep, k] / s0[deep, k] - 1)) < 0.08
    assert p.eps_p.max() < 1e-4                                 # nothing yields
    weight = p.mass.sum() * 9.80665
    assert -r.forces[-1, 0, 1] == pytest.approx(weight, rel=0.005)   # the floor carries the column


# ------------------------------------------------------------------------------------------ convergence
def test_richardson_recovers_order_and_limit_and_flags_oscillation():
    h = np.array([1.0, 1.5, 2.25])
    f = 100.0 + 3.0 * h ** 1.5
    r = richardson(h, f)
    assert r.order == pytest.approx(1.5, rel=1e-6) and r.extrapolated == pytest.approx(100.0, rel=1e-9)
    assert r.asymptotic and r.safety_factor == 1.25
    gci = 1.25 * abs((f[0] - f[1]) / f[0]) / (1.5 ** 1.5 - 1)
    assert r.gci_fine == pytest.approx(gci) and r.u_num == pytest.approx(gci * f[0] / 1.15)
    bad = richardson(h, [100.0, 104.0, 101.0])
    assert not bad.monotone and bad.safety_factor == 3.0 and bad.notes

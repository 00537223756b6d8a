"""Rust RK4 time integration of the linear state space (issue: growth rate equals the critical eigenvalue)."""

import numpy as np
import pytest

from twbrs import System, TwbrsInputError, cases, flutter, simulate
from twbrs.simulate import initial_state


@pytest.fixture(scope="module")
def supercritical():
    case = cases.load("goland")
    cp = flutter(case).critical
    return System.from_case(case, 1.02 * cp.mach)


def _growth_rate(t, y, t_from):
    from scipy.signal import find_peaks

    pk, _ = find_peaks(np.abs(y))
    sel = pk[t[pk] > t_from]
    return np.polyfit(t[sel], np.log(np.abs(y[sel])), 1)[0]


def test_growth_rate_equals_real_part_of_critical_eigenvalue(supercritical):
    ev = supercritical.eigenvalues()
    lam = ev[np.argmax(ev.real)]
    assert lam.real > 0
    res = simulate(supercritical, 12.0, 2e-4, every=5)
    ds = res.dataset
    g = _growth_rate(ds.time.values, ds.tip_v0.values, 6.0)
    assert g == pytest.approx(lam.real, rel=0.01)


def test_rk4_matches_matrix_exponential_and_converges_at_fourth_order():
    from scipy.linalg import expm

    system = System.from_case(cases.load("barmby-40A-1"), 0.5)
    x0 = initial_state(system)
    t_end = 0.05
    exact = expm(system.A * t_end) @ x0
    c = system.output_matrix()
    errs = []
    for dt in (2e-5, 1e-5):
        r = simulate(system, t_end, dt)
        errs.append(np.abs(r.final_state - exact).max())
        # RK4 truncation error at dt = 2e-5 s is about 1e-6 of the tip response here (the 16× ratio below is the check)
        assert np.allclose(r.dataset.tip_v0.values[-1], (c @ exact)[0], rtol=1e-5, atol=1e-15)
    assert errs[0] / errs[1] == pytest.approx(16.0, rel=0.2)


def test_outputs_decimation_and_resume_bitwise(supercritical):
    whole = simulate(supercritical, 0.4, 1e-4, every=10)
    first = simulate(supercritical, 0.2, 1e-4, every=10)
    second = simulate(supercritical, 0.4, 1e-4, first.final_state, t0=first.final_time, every=10)
    assert np.array_equal(whole.final_state, second.final_state)
    assert whole.dataset.sizes["time"] == 401 and whole.steps == 4000
    assert np.array_equal(whole.dataset.tip_v0.values[200:], second.dataset.tip_v0.values)


def test_a_resumed_run_counts_the_steps_of_its_continuation(supercritical, tmp_path):
    # stats of a resumed RK4 run are those of the continuation (2000 steps of 1e-4 s from 0.2 to 0.4 s), as for DOP853
    from twbrs.simulate import resume

    first = simulate(supercritical, 0.2, 1e-4, every=10)
    path = tmp_path / "first.nc"
    first.save(path)
    again = resume(path, 0.4)
    assert again.stats["accepted"] == 2000 and again.stats["rejected"] == 0
    assert again.stats["evaluations"] >= 4 * 2000
    assert again.dataset.sizes["time"] == 401


def test_divergence_stops_with_its_time_and_keeps_samples(supercritical):
    res = simulate(supercritical, 50.0, 1e-4, bound=1e-4)
    assert res.diverged and res.status == "diverged"
    assert 0.0 < res.stop_time < 50.0
    assert res.dataset.time.values[-1] <= res.stop_time
    assert np.abs(res.final_state).max() <= 1e-4
    assert "exceeds the bound" in res.message


def test_default_initial_condition_is_the_papers():
    # paper Section 4.3: 1e-6 on every modal coordinate, at rest, lag states zero
    s = System.from_case(cases.load("goland"), 0.5)
    x0 = initial_state(s)
    assert np.all(x0[: s.n_modes] == 1e-6) and np.all(x0[s.n_modes :] == 0.0)


def test_bad_input(supercritical):
    with pytest.raises(TwbrsInputError, match="dt"):
        simulate(supercritical, 1.0, -1e-3)
    with pytest.raises(TwbrsInputError, match="x0"):
        simulate(supercritical, 1.0, 1e-3, np.zeros(3))
    with pytest.raises(TwbrsInputError, match="x0 contains NaN"):
        simulate(supercritical, 1.0, 1e-3, np.full(supercritical.n_states, np.nan))
    with pytest.raises(TwbrsInputError, match="outputs"):
        simulate(supercritical, 1.0, 1e-3, outputs=("root_shear",))
    with pytest.raises(TwbrsInputError, match="t_end"):
        simulate(supercritical, 0.0, 1e-3)


def test_ensemble_members_use_their_own_outputs_and_events():
    """Two composite wings of different fiber angle (different modes): each ensemble member's outputs and
    Poincaré crossings equal those of its own single run (they used to come from the first member's modes)."""

    from twbrs.simulate import simulate_ensemble

    systems = [
        System.from_case(cases.load("composite-cas", {"structure.fiber_angle": a}), 0.66) for a in (-75.0, -60.0)
    ]
    assert not np.array_equal(systems[0].modes.tip["phi"], systems[1].modes.tip["phi"])
    runs = simulate_ensemble(systems, 0.4, 2e-4, every=5, events=("tip_phi", "both"))
    for s, r in zip(systems, runs):
        alone = simulate(s, 0.4, 2e-4, every=5, events=("tip_phi", "both"))
        assert np.array_equal(r.dataset.tip_phi.values, alone.dataset.tip_phi.values)
        assert np.array_equal(r.dataset.event_time.values, alone.dataset.event_time.values)
        assert np.array_equal(r.dataset.time.values, alone.dataset.time.values)
    assert r.dataset.sizes["event"] > 2


def test_ensemble_refuses_members_of_another_layout():
    from twbrs.simulate import simulate_ensemble

    a = System.from_case(cases.load("composite-cas"), 0.6)
    b = System.from_case(cases.load("composite-cas", {"model.indicial": "paper"}), 0.6)
    with pytest.raises(TwbrsInputError, match=r"systems\[1\] has .* states"):
        simulate_ensemble([a, b], 0.01, 2e-4)

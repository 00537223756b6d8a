"""No silent wrong answers, no lost work: RK4 stability, divergence, amplitudes, end time, Ctrl-C, resume, output
paths, argument checks, types and messages (the command line and the Python API)."""

import importlib
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import twbrs
from twbrs import SimulationInterrupted, System, TwbrsInputError, TwbrsWarning, cases, simulate
from twbrs.cli import main
from twbrs.simulate import (
    default_time_step,
    divergence_bound,
    initial_state,
    load_result,
    resume,
    rk4_amplification,
    rk4_step_limit,
)

PY = sys.executable


def run(capsys, *args):
    code = main(list(args))
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture(scope="module")
def goland03():
    return System.from_case(cases.load("goland"), 0.3)


def _not_called(*args, **kwargs):
    raise AssertionError("the computation ran before the arguments were checked")


# --- 1. wrong answers with no warning --------------------------------------------------------------------------


def test_rk4_stability_polynomial_and_its_limits():
    # R(z) = 1 + z + z²/2 + z³/6 + z⁴/24: the real-axis limit is 2.785293563…, the imaginary-axis one 2√2
    assert rk4_amplification(-1.0) == pytest.approx(1 - 1 + 0.5 - 1 / 6 + 1 / 24)
    dt, lam = rk4_step_limit(np.array([-1.0, -0.5]))
    assert dt == pytest.approx(2.785293563405282, rel=1e-9) and lam == -1.0
    dt, _ = rk4_step_limit(np.array([10j, -10j]))
    assert dt == pytest.approx(2 * math.sqrt(2) / 10, rel=1e-9)
    # a physical instability (Re λ > 0) is checked on its oscillatory part, not refused outright
    dt, _ = rk4_step_limit(np.array([0.1 + 10j]))
    assert dt == pytest.approx(2 * math.sqrt(2) / 10, rel=1e-9)
    # the limit is stable, and just past it is not
    ev = np.array([-3.0 + 40j, -3.0 - 40j, -500.0])
    dt, _ = rk4_step_limit(ev)
    assert np.all(np.abs(rk4_amplification(ev * dt)) <= 1 + 1e-12)
    assert np.any(np.abs(rk4_amplification(ev * dt * 1.001)) > 1)


def test_a_step_past_the_stability_limit_is_refused(goland03, capsys):
    with pytest.raises(TwbrsInputError) as err:
        simulate(goland03, 1.0, 0.002)
    msg = str(err.value)
    # the limit found independently: the largest dt with |R(λ dt)| ≤ 1 for every eigenvalue, by bisection
    ev = np.linalg.eigvals(goland03.A)
    ev = np.where(ev.real > 0, 1j * ev.imag, ev)  # growth is physics: its oscillatory part sets the limit
    lo, hi = 0.0, 0.002
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if np.all(np.abs(rk4_amplification(ev * mid)) <= 1 + 1e-12) else (lo, mid)
    assert "dt = 0.002" in msg and f"dt <= {lo:.6g} s" in msg
    code, out, err_text = run(capsys, "simulate", "goland", "--mach", "0.3", "--t-end", "1", "--dt", "0.002", "--json")
    assert code == 2 and out == "" and "--dt" in err_text and "stability limit" in err_text and "--force" in err_text


def test_a_forced_unstable_run_is_reported_as_diverged(capsys):
    # before: "diverged": false with a tip amplitude of 1.7e220 (dt = 0.002) or 0.0 from one sample (dt = 0.05)
    for dt in ("0.002", "0.05"):
        code, out, err = run(
            capsys, "simulate", "goland", "--mach", "0.3", "--t-end", "1", "--dt", dt, "--force", "--json"
        )
        data = json.loads(out)
        assert code == 0 and data["diverged"] and data["status"] == "diverged", dt
        assert data["tip_v0_amplitude"] is None and "diverged" in data["amplitude_note"]
        assert data["stop_time"] < 1.0 and "exceeds the bound" in data["message"]
        assert "stability limit" in err and "diverged" in err


def test_default_bound_stops_unbounded_growth(goland03):
    with pytest.warns(TwbrsWarning):
        res = simulate(goland03, 1.0, 0.002, force=True)
    assert res.diverged and np.all(np.isfinite(res.final_state))
    assert np.abs(res.final_state).max() <= res.settings["bound"]
    assert res.settings["bound"] == pytest.approx(divergence_bound(goland03, initial_state(goland03)))


def test_a_limit_cycle_stays_far_below_the_default_bound():
    case = cases.load("composite-cas", {"model.indicial": "paper"})
    cp = twbrs.flutter(case).critical
    s = System.from_case(case, 1.05 * cp.mach)
    res = simulate(s, 20.0, 2e-4, every=50)
    assert res.status == "completed"
    assert np.abs(res.final_state).max() < 1e-4 * divergence_bound(s)


def test_no_amplitude_from_a_window_shorter_than_a_period(capsys):
    # the last 20 % of 0.05 s is 0.01 s, a tenth of the longest modal period (2π/48 s): before, an amplitude
    code, out, _ = run(capsys, "simulate", "goland", "--mach", "0.3", "--t-end", "0.05", "--json")
    data = json.loads(out)
    assert code == 0 and data["tip_v0_amplitude"] is None and data["tip_phi_amplitude"] is None
    assert "longest modal period" in data["amplitude_note"]
    code, out, _ = run(capsys, "simulate", "goland", "--mach", "0.3", "--t-end", "1.0", "--json")
    data = json.loads(out)
    assert data["tip_v0_amplitude"] > 0 and "amplitude_note" not in data


def test_t_end_is_reached_exactly(goland03, capsys):
    # 1.0 / 0.0007 = 1428.57 steps: whole steps, then one shortened step to 1.0
    res = simulate(goland03, 1.0, 0.0007, every=10)
    assert res.final_time == 1.0 and res.status == "completed" and res.steps == 1429
    assert res.resume_step == 1428 and res.resume_time == pytest.approx(0.9996)
    assert np.all(np.diff(res.dataset.time.values) == pytest.approx(0.007))  # the history stays on its grid
    _, out, _ = run(capsys, "simulate", "goland", "--mach", "0.3", "--t-end", "1", "--dt", "0.0007", "--json")
    data = json.loads(out)
    assert data["time_reached"] == 1.0 and data["t_end"] == 1.0


# --- 2. tracebacks and lost work -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "args, words",
    [
        (
            ["modes", "goland", "--set", "model.indicial=foo", "--set", "model.aerodynamics=incompressible"],
            ["model.indicial = 'foo'", "valid values", "exact"],
        ),
        (["simulate", "goland", "--mach", "0.3", "--t-end", "0.1", "--bound", "-1"], ["--bound", "valid range"]),
        (["simulate", "goland", "--mach", "0.3", "--t-end", "0.1", "--bound", "0"], ["--bound"]),
        (["simulate", "goland", "--mach", "0.3", "--t-end", "0.1", "--bound", "nan"], ["--bound"]),
        (["simulate", "goland", "--mach", "0.3", "--t-end", "0.1", "--dt", "0"], ["--dt", "> 0"]),
        (["simulate", "goland", "--mach", "0.3", "--t-end", "0.1", "--dt=-1e-4"], ["--dt", "> 0"]),
        (["simulate", "goland", "--mach", "0.3", "--t-end", "0.1", "--dt", "-0.001"], ["--dt", "> 0"]),
        (
            ["modes", "composite-cas", "--set", "structure.material.E1=1e30"],
            ["structure.material.E1 = 1e+30", "valid range"],
        ),
        (["modes", "composite-cas", "--set", "structure.height=1e30"], ["structure.height = 1e+30", "valid range"]),
        (["modes", "goland", "--set", "structure.EI=1e30"], ["structure.EI = 1e+30", "valid range", "N m^2"]),
        (["modes", "goland", "--set", "structure.EI=1e-30"], ["structure.EI = 1e-30", "valid range"]),
        (["bifurcation", "goland", "--mach-ratios", "1.01", "--t-end", "1", "--lyapunov", "-1"], ["--lyapunov"]),
        (["bifurcation", "goland", "--mach-ratios", "1.01", "--t-end", "1", "--transient", "1.5"], ["--transient"]),
        (["flutter", "goland", "--set", "model.aspect_ratio=foo"], ["model.aspect_ratio = 'foo'", "full-span", "inf"]),
        (["flutter", "goland", "--set", "model.modes=3.0"], ["model.modes = 3.0 is not an integer"]),
    ],
)
def test_bad_input_is_one_error_line(capsys, args, words):
    code, _, err = run(capsys, *args)
    assert code == 2 and "Traceback" not in err and "twbrs: error:" in err
    for w in words:
        assert w in err, (w, err)


def test_reasonable_extreme_values_still_work(capsys):
    assert run(capsys, "modes", "goland", "--set", "structure.EI=1e13")[0] == 0
    assert run(capsys, "modes", "goland", "--set", "structure.EI=0.3")[0] == 0


def test_case_file_encodings(tmp_path, capsys):
    good = cases._files()["goland"].read_bytes()
    (tmp_path / "bom.toml").write_bytes(b"\xef\xbb\xbf" + good)
    code, out, _ = run(capsys, "modes", str(tmp_path / "bom.toml"), "--json")
    assert code == 0 and json.loads(out)["case"] == "goland"
    (tmp_path / "u16.toml").write_bytes(good.decode().encode("utf-16"))
    code, _, err = run(capsys, "modes", str(tmp_path / "u16.toml"))
    assert code == 2 and "UTF-16" in err and "UTF-8" in err
    (tmp_path / "latin.toml").write_bytes(good.replace(b"Standard", b"Standard \xe9"))
    code, _, err = run(capsys, "modes", str(tmp_path / "latin.toml"))
    assert code == 2 and "not UTF-8" in err and "0xe9" in err and "line 2" in err


@pytest.mark.parametrize("option", ["--plot", "--save"])
def test_unwritable_output_paths_are_refused_before_the_sweep(tmp_path, capsys, monkeypatch, option):
    flutter_module = importlib.import_module("twbrs.flutter")

    monkeypatch.setattr(flutter_module, "flutter", _not_called)
    suffix = ".png" if option == "--plot" else ".nc"
    for path, words in [
        (str(tmp_path / "missing" / f"f{suffix}"), ["does not exist"]),
        (str(tmp_path), ["is a folder"]),
        ("", ["empty"]),
    ]:
        code, _, err = run(capsys, "flutter", "goland", option, path)
        assert code == 2 and option in err, err
        for w in words:
            assert w in err
    if option == "--plot":
        code, _, err = run(capsys, "flutter", "goland", "--plot", str(tmp_path / "f.xyz"))
        assert code == 2 and "'.xyz'" in err and ".png" in err


def test_simulate_and_bifurcation_outputs_are_checked_first(tmp_path, capsys, monkeypatch):
    import twbrs.dynamics

    sim = importlib.import_module("twbrs.simulate")

    monkeypatch.setattr(sim, "simulate", _not_called)
    monkeypatch.setattr(twbrs.dynamics, "bifurcation", _not_called)
    code, _, err = run(capsys, "simulate", "goland", "--mach", "0.3", "--t-end", "1", "--out", "")
    assert code == 2 and "--out" in err and "empty" in err
    code, _, err = run(
        capsys, "simulate", "goland", "--mach", "0.3", "--t-end", "1", "--out", str(tmp_path / "no" / "r.nc")
    )
    assert code == 2 and "does not exist" in err
    code, _, err = run(
        capsys, "bifurcation", "goland", "--mach-ratios", "1.01", "--t-end", "1", "--plot", str(tmp_path / "b.txt")
    )
    assert code == 2 and "--plot" in err and "'.txt'" in err


def test_validate_checks_its_output_before_computing(capsys, monkeypatch):
    import twbrs.validate

    monkeypatch.setattr(twbrs.validate, "report", _not_called)
    code, _, err = run(capsys, "validate", "--out", "/nonexistent/v.md")
    assert code == 2 and "--out" in err and "does not exist" in err


def test_a_run_that_hits_the_bound_is_reported_and_saved(tmp_path, capsys):
    # the bound is below the initial state: the run stops at its first step (before: "the run has 1 sample(s)")
    nc = tmp_path / "r.nc"
    code, out, err = run(
        capsys, "simulate", "goland", "--mach", "0.3", "--t-end", "1", "--bound", "1e-7", "--out", str(nc), "--json"
    )
    data = json.loads(out)
    assert code == 0 and data["diverged"] and data["stop_time"] > 0 and data["out"] == str(nc)
    assert "diverged" in err
    saved = load_result(nc)
    assert saved.status == "diverged" and np.all(np.isfinite(saved.final_state))


def test_huge_t_end_is_refused_before_allocating():
    # before: the process aborted on a failed allocation of terabytes
    proc = subprocess.run(
        [PY, "-m", "twbrs", "simulate", "goland", "--mach", "0.4", "--t-end", "1e9"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 2, proc.stderr
    assert "--every" in proc.stderr and "memory" in proc.stderr and "Traceback" not in proc.stderr


def test_bifurcation_checks_every_argument_before_running(monkeypatch):
    bif = importlib.import_module("twbrs.dynamics.bifurcation")
    monkeypatch.setattr(bif, "simulate_ensemble", _not_called)
    case = cases.load("goland")
    with pytest.raises(TwbrsInputError, match="lyapunov = -1"):
        bif.bifurcation(case, [1.01], 1.0, lyapunov=-1)
    with pytest.raises(TwbrsInputError, match="threads"):
        bif.bifurcation(case, [1.01], 1.0, threads=-2)
    with pytest.raises(TwbrsInputError, match="dt"):
        bif.bifurcation(case, [1.01], 1.0, dt=0.0)


def _same_run(a, b) -> None:
    assert set(a.data_vars) == set(b.data_vars)
    assert np.array_equal(a.time.values, b.time.values)
    for name in a.data_vars:
        assert np.array_equal(a[name].values, b[name].values), name


def test_resume_continues_bit_for_bit(tmp_path, capsys):
    # 0.3 / 1.3e-4 is not a whole number (a shortened last step), and every = 7 does not divide the steps
    common = ["goland", "--mach", "0.45", "--dt", "1.3e-4", "--every", "7", "--poincare"]
    whole, part = tmp_path / "whole.nc", tmp_path / "part.nc"
    assert run(capsys, "simulate", *common, "--t-end", "0.6", "--out", str(whole))[0] == 0
    assert run(capsys, "simulate", *common, "--t-end", "0.3", "--out", str(part))[0] == 0
    first = load_result(part)
    assert first.final_time == 0.3 and first.resume_time < 0.3
    code, out, _ = run(capsys, "simulate", "--resume", str(part), "--t-end", "0.6", "--json")
    assert code == 0 and json.loads(out)["time_reached"] == 0.6
    a, b = load_result(whole), load_result(part)
    _same_run(a.dataset, b.dataset)
    assert np.array_equal(a.final_state, b.final_state) and a.final_time == b.final_time
    assert a.dataset.sizes["event"] > 0
    # the file alone repeats the run: case content, overrides, Mach number and settings
    attrs = b.dataset.attrs
    assert "bending-torsion" in attrs["case_toml"] and json.loads(attrs["case_overrides"]) == {}
    assert b.settings["every"] == 7 and b.settings["dt"] == 1.3e-4 and b.settings["events"] == [["tip_phi", "both"]]
    code, _, err = run(capsys, "simulate", "--resume", str(part), "--t-end", "0.9", "--mach", "0.5")
    assert code == 2 and "--mach" in err


def test_resume_refuses_a_diverged_run(tmp_path, capsys):
    nc = tmp_path / "d.nc"
    run(capsys, "simulate", "goland", "--mach", "0.3", "--t-end", "1", "--bound", "1e-7", "--out", str(nc))
    code, _, err = run(capsys, "simulate", "--resume", str(nc), "--t-end", "2")
    assert code == 2 and "diverged" in err


INTERRUPT_API = """
import sys
import numpy as np
from twbrs import SimulationInterrupted, System, cases, simulate
from twbrs.simulate import resume
s = System.from_case(cases.load("composite-cas", {"model.indicial": "paper"}), 0.6)
print("ready", flush=True)
try:
    simulate(s, 1e5, 2e-4, every=1000, events=("tip_phi", "both"), progress=True)   # an hour if not interrupted
except SimulationInterrupted as exc:
    r = exc.result
    r.save(sys.argv[1])
    print("interrupted", r.status, repr(r.final_time), flush=True)
"""


@pytest.mark.skipif(os.name != "posix", reason="POSIX signals")
def test_ctrl_c_in_the_api_keeps_the_run_and_it_resumes(tmp_path):
    assert issubclass(SimulationInterrupted, KeyboardInterrupt)  # code that catches Ctrl-C keeps working
    nc = tmp_path / "i.nc"
    proc = subprocess.Popen(
        [PY, "-c", INTERRUPT_API, str(nc)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    assert proc.stdout.readline().strip() == "ready"
    time.sleep(1.5)  # inside the run by now
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    word, status, t_stop = out.split()
    assert word == "interrupted" and status == "interrupted" and float(t_stop) > 0
    saved = load_result(nc)
    assert saved.status == "interrupted" and saved.dataset.sizes["time"] > 1
    t_end = saved.resume_time + 0.5
    continued = resume(nc, t_end)
    whole = simulate(saved.system, t_end, 2e-4, every=1000, events=("tip_phi", "both"))
    _same_run(whole.dataset, continued.dataset)
    assert np.array_equal(whole.final_state, continued.final_state)


INTERRUPT_CLI = """
import sys
import twbrs.cli, twbrs.simulate, twbrs.system, twbrs.cases, xarray, h5netcdf
from twbrs import cases, System
System.from_case(cases.load("composite-cas", {"model.indicial": "paper"}), 0.6)  # warm: the run starts at once
print("ready", flush=True)
sys.exit(twbrs.cli.main(sys.argv[1:]))
"""


@pytest.mark.skipif(os.name != "posix", reason="POSIX signals")
def test_ctrl_c_on_the_command_line_writes_the_run(tmp_path):
    nc = tmp_path / "run.nc"
    args = [
        "simulate",
        "composite-cas",
        "--set",
        "model.indicial=paper",
        "--mach",
        "0.6",
        "--t-end",
        "1e6",
        "--dt",
        "2e-4",
        "--every",
        "1000",
        "--out",
        str(nc),
    ]
    proc = subprocess.Popen([PY, "-c", INTERRUPT_CLI, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready"
    time.sleep(2.0)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    lines = err.strip().splitlines()
    assert "Traceback" not in err and lines[-1].startswith("twbrs: interrupted at t = ")
    assert sum("interrupted" in ln for ln in lines) == 1 and "--resume" in lines[-1] and str(nc) in lines[-1]
    saved = load_result(nc)
    assert saved.status == "interrupted" and saved.dataset.attrs["status"] == "interrupted"
    assert saved.final_time > 0 and saved.dataset.sizes["time"] >= 1


# --- 3. consistency and messages -------------------------------------------------------------------------------


def test_aspect_ratio_inf_is_accepted(tmp_path, capsys):
    c = cases.load("goland", {"model.aspect_ratio": math.inf})
    assert c.aspect_ratio == math.inf and c.model["aspect_ratio"] == "inf"
    text = cases._files()["goland"].read_text() + "\n[model]\naspect_ratio = inf\n"
    (tmp_path / "ar.toml").write_text(text)
    assert twbrs.Case.from_toml(tmp_path / "ar.toml").aspect_ratio == math.inf
    code, _, _ = run(capsys, "modes", "goland", "--set", "model.aspect_ratio=inf", "--json")
    assert code == 0


def test_values_are_printed_as_given(goland):
    with pytest.raises(TwbrsInputError, match=r"mach = 0\.80000001 is out of range"):
        System.from_case(goland, 0.80000001)
    with pytest.raises(TwbrsInputError, match=r"model\.modes = 3\.0 is not an integer"):
        goland.with_overrides({"model.modes": 3.0})


def test_a_string_is_never_a_number(goland, goland03):
    with pytest.raises(TwbrsInputError, match="structure.EI = '16.2' is a string"):
        goland.with_overrides({"structure.EI": "16.2"})
    with pytest.raises(TwbrsInputError, match="dt = '0.001' is a string"):
        simulate(goland03, 1.0, "0.001")
    with pytest.raises(TwbrsInputError, match="t_end = '1' is a string"):
        simulate(goland03, "1", 1e-4)
    with pytest.raises(TwbrsInputError, match="x0 has complex entries"):
        simulate(goland03, 0.01, 1e-4, np.full(goland03.n_states, 1e-6 + 0j))
    with pytest.raises(TwbrsInputError, match="x0 has object entries"):
        simulate(goland03, 0.01, 1e-4, np.full(goland03.n_states, 1e-6, dtype=object))
    with pytest.raises(TwbrsInputError, match="bound = True"):
        simulate(goland03, 0.01, 1e-4, bound=True)


def test_single_names_for_events_and_outputs(goland03):
    res = simulate(goland03, 0.5, 1e-4, outputs="tip_v0", events="tip_phi")
    assert list(res.dataset.data_vars)[:1] == ["tip_v0"] and "tip_phi" not in res.dataset
    assert res.dataset.sizes["event"] > 0 and set(res.dataset.event_output.values) == {"tip_phi"}
    with pytest.raises(TwbrsInputError, match="outputs = \\(\\) is empty"):
        simulate(goland03, 0.5, 1e-4, outputs=())


def test_a_string_is_not_a_sweep(goland):
    from twbrs.sweep import flutter_sweep, parameter_grid

    with pytest.raises(TwbrsInputError, match="not a list of values"):
        flutter_sweep(goland, {"flow.sweep": "10"})
    with pytest.raises(TwbrsInputError, match="not a list of values"):
        parameter_grid("test", {"flow.sweep": "10"})


def test_flutter_takes_a_case_name():
    assert twbrs.flutter("goland").critical.kind == "flutter"
    with pytest.raises(TwbrsInputError, match="expected a twbrs.Case, a built-in case name"):
        twbrs.flutter(42)


def test_broken_pipe_exits_quietly():
    proc = subprocess.run(f"{PY} -m twbrs cases | head -2", shell=True, capture_output=True, text=True, timeout=120)
    assert len(proc.stdout.splitlines()) == 2 and proc.stderr == ""


def test_version(capsys):
    code, out, _ = run(capsys, "--version")
    assert code == 0 and out.strip() == f"twbrs {twbrs.__version__}"


def test_help_texts_follow_the_registry_and_the_readme(capsys):
    from twbrs.aero import indicial
    from twbrs.cli import build_parser

    indicial.register(
        "test-only-source", (0.1, 0.5), "a source registered by the test", auto=indicial.INCOMPRESSIBLE_AUTO
    )(lambda m: None)
    try:
        text = build_parser()._subparsers._group_actions[0].choices["indicial"].format_help()
        for name in indicial.sources():
            assert name in text
    finally:
        indicial._SOURCES.pop("test-only-source")
    code, out, _ = run(capsys, "--help")
    assert code == 0 and "Tables 2, 4, 6 and Fig. 5" in out
    assert "Tables 2, 4, 6 and Fig. 5" in Path(__file__).parents[1].joinpath("README.md").read_text()


def test_json_has_units_and_files_have_the_case(tmp_path, capsys):
    nc = tmp_path / "f.nc"
    code, out, _ = run(
        capsys,
        "flutter",
        "goland",
        "--json",
        "--save",
        str(nc),
        "--set",
        "structure.cg_offset=0.1",
        "--mach-range",
        "0.3:0.6",
        "--points",
        "7",
    )
    data = json.loads(out)
    assert code == 0 and data["units"]["speed"] == "m/s" and data["units"]["frequency"] == "rad/s"
    import xarray as xr

    with xr.open_dataset(nc, engine="h5netcdf") as ds:
        case = cases.load("goland", {"structure.cg_offset": 0.1})
        assert json.loads(ds.attrs["model"]) == json.loads(json.dumps(case.resolved_model()))
        assert json.loads(ds.attrs["case_overrides"]) == {"structure.cg_offset": 0.1}
        assert ds.attrs["case_toml"] == cases._files()["goland"].read_text()
        assert twbrs.Case.from_dict(json.loads(ds.attrs["case_json"])) == case
    sim = tmp_path / "s.nc"
    code, out, _ = run(
        capsys,
        "simulate",
        "goland",
        "--mach",
        "0.4",
        "--t-end",
        "0.2",
        "--json",
        "--out",
        str(sim),
        "--set",
        "model.modes=5",
    )
    assert code == 0 and json.loads(out)["units"]["time_reached"] == "s"
    with xr.open_dataset(sim, engine="h5netcdf") as ds:
        assert json.loads(ds.attrs["case_overrides"]) == {"model.modes": 5} and "model" in ds.attrs
    bif = tmp_path / "b.nc"
    code, out, _ = run(
        capsys,
        "bifurcation",
        "goland",
        "--mach-ratios",
        "0.9",
        "--t-end",
        "0.5",
        "--json",
        "--out",
        str(bif),
        "--set",
        "model.modes=4",
    )
    assert code == 0 and json.loads(out)["units"]["mach_ratio"] == "1"
    with xr.open_dataset(bif, engine="h5netcdf") as ds:
        assert json.loads(ds.attrs["case_overrides"]) == {"model.modes": 4} and "case_json" in ds.attrs


def test_a_warning_is_shown_once(capsys):
    code, _, err = run(
        capsys,
        "flutter",
        "goland",
        "--set",
        "model.indicial=paper",
        "--set",
        "model.extrapolate=true",
        "--mach-range",
        "0.1:0.5",
        "--points",
        "5",
    )
    assert code == 0
    assert err.count("twbrs: warning: model.indicial = 'paper' evaluated at") == 1


def test_import_is_lazy_and_every_public_name_works():
    code = (
        "import sys, twbrs; heavy = [m for m in ('xarray', 'scipy', 'matplotlib', 'pandas') if m in sys.modules]; "
        "print(heavy); from twbrs import " + ", ".join(twbrs.__all__) + "; print('ok')"
    )
    out = subprocess.run([PY, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.stdout.splitlines() == ["[]", "ok"], out.stderr
    importlib.import_module("twbrs.simulate")  # the submodule does not replace the function
    assert callable(twbrs.simulate) and callable(twbrs.flutter)
    out = subprocess.run([PY, "-m", "twbrs", "--help"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0


def test_blas_threads_are_limited_for_eigenvalues(monkeypatch):
    # BLAS runs on one thread during the dense eigen-solve (twbrs._blas), and as before once it is done
    import threadpoolctl

    def blas_threads():
        return {i["num_threads"] for i in threadpoolctl.threadpool_info() if i["user_api"] == "blas"}

    before, seen = blas_threads(), []
    real = np.linalg.eigvals

    def spy(a):
        seen.append(blas_threads())
        return real(a)

    monkeypatch.setattr(np.linalg, "eigvals", spy)
    s = System.from_case(cases.load("goland"), 0.3)
    default_time_step(s)
    assert seen == [{1}]
    s.eigenvalues()
    assert len(seen) == 1  # computed once per A
    assert blas_threads() == before


def test_a_long_run_prints_its_cost(capsys, monkeypatch):
    run_module = importlib.import_module("twbrs.simulate.run")
    monkeypatch.setattr(run_module, "LONG_RUN", 0.0)  # every run counts as long
    code, _, err = run(capsys, "simulate", "goland", "--mach", "0.3", "--t-end", "0.5")
    assert code == 0 and "steps of dt" in err and "estimated" in err


def test_one_blas_thread_also_for_a_blas_loaded_later():
    # the controller is kept, and made again when modules were imported since: scipy.special brings scipy's own
    # OpenBLAS without scipy.linalg
    code = (
        "import numpy, threadpoolctl\n"
        "from twbrs._blas import one_thread\n"
        "with one_thread(): pass\n"
        "import scipy.special\n"
        "with one_thread():\n"
        "    inside = sorted(i['num_threads'] for i in threadpoolctl.threadpool_info() if i['user_api'] == 'blas')\n"
        "print(len(inside), set(inside))\n"
    )
    out = subprocess.run([PY, "-c", code], capture_output=True, text=True, timeout=120)
    n, threads = out.stdout.split(maxsplit=1)
    assert int(n) >= 1 and threads.strip() == "{1}", out.stderr

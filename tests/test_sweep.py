"""``fjrobots sweep``: parameter parsing, CSV rows, resume after an interruption."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import fjrobots
from fjrobots import InvalidParameterError
from fjrobots.cli import main
from fjrobots.studies.sweep import SweepSpec, apply_parameters, parse_parameter, run_key, run_sweep


def rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_parse_parameter_forms():
    assert parse_parameter("gains.k1=100,130,160").values == (100.0, 130.0, 160.0)
    assert parse_parameter("loop.rate=500:2000:4").values == (500.0, 1000.0, 1500.0, 2000.0)
    np.testing.assert_allclose(parse_parameter("loop.noise=1e-6:1e-4:3log").values,
                               [1e-6, 1e-5, 1e-4])  # fmt: skip
    assert parse_parameter("loop.delay=0,1,2").values == (0, 1, 2)
    assert parse_parameter("loop.controller=dsc,motor-pd").values == ("dsc", "motor-pd")
    assert parse_parameter("loop=ideal,sampled").values == ("ideal", "sampled")
    assert parse_parameter("loop.torque_limit=urdf,50").values == ("urdf", 50.0)
    assert parse_parameter("loop.limit_known=true,false").values == (True, False)
    assert parse_parameter("loop.Km_scale=0.9,1.1").values == (0.9, 1.1)
    a = parse_parameter("loop.payload=0:2")
    assert a.values is None and (a.low, a.high) == (0.0, 2.0)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("gains.k1", "is not NAME=VALUES"),
        ("gain.k1=1", "unknown namespace 'gain'"),
        ("gains.k9=1", "gains has no field 'k9'; choose one of l1"),
        ("loop.rate=fast", "loop.rate is 'fast'; it must be a number > 0 \\[Hz\\]"),
        ("loop.delay=0.5", "loop.delay is 0.5; it must be a whole number >= 0 \\[samples\\]"),
        ("loop.noise_q=-1", "loop.noise_q is -1.0; it must be a number >= 0"),
        ("loop.noise=0:1:3log", "bad range"),
        ("loop.controller=dsc,pid", "loop.controller 'pid' is unknown; choose one of dsc"),
        ("loop.km_scale=1", "loop has no field 'km_scale'; choose one of .*Km_scale"),
        ("loop=ideal,fast", "'fast' is not one of sampled, ideal"),
        # the old namespaces are gone: their options are loop.* now
        ("controller=dsc,pid", "unknown namespace 'controller'"),
        ("mismatch.payload=0:2", "unknown namespace 'mismatch'"),
    ],
)
def test_parse_parameter_errors(text, match):
    with pytest.raises(InvalidParameterError, match=match):
        parse_parameter(text)


def test_grid_needs_discrete_values_and_random_is_seeded():
    spec = SweepSpec(axes=(parse_parameter("loop.payload=0:2"),))
    with pytest.raises(InvalidParameterError, match="needs --random N"):
        spec.runs()
    axes = (parse_parameter("loop.payload=0:2"), parse_parameter("loop.rate=1000,2000"))
    r1 = SweepSpec(axes=axes, random=20, seed=3).runs()
    assert r1 == SweepSpec(axes=axes, random=20, seed=3).runs()
    assert r1 != SweepSpec(axes=axes, random=20, seed=4).runs()
    assert all(0 <= p["loop.payload"] <= 2 and p["loop.rate"] in (1000, 2000) for p in r1)


def test_apply_parameters_aliases():
    sc = fjrobots.paper_scenario(t_final=1.0)
    sc2 = apply_parameters(sc, {"gains.tau": 2e-3, "loop.noise": 1e-5, "robot.Km": 30.0,
                                "loop.controller": "motor-pd", "loop.payload": 0.5,
                                "loop.Km_scale": 1.1, "scenario.t_final": 0.5})  # fmt: skip
    g, loop = sc2.gains, sc2.loop
    assert (g.tau2, g.tau3, g.tau4) == (2e-3, 2e-3, 2e-3)
    assert (loop.noise_q, loop.noise_qm) == (1e-5, 1e-5)
    assert (loop.mismatch.payload, loop.mismatch.Km_scale) == (0.5, 1.1)
    assert np.all(sc2.robot.Km == 30.0) and loop.controller == "motor-pd" and sc2.t_final == 0.5
    # gains.* over a design rule are overrides: the rest is designed for the run's loop
    rule = sc.replace(gains=fjrobots.GainRule())
    d = apply_parameters(rule, {"gains.k1": 123.0, "loop.rate": 2000.0})
    assert d.rule == fjrobots.GainRule(overrides={"k1": 123.0}) and d.loop.rate == 2000.0
    at_2k = fjrobots.default_gains(sc.robot, reference=sc.reference, rate=2000.0)
    assert d.gains == at_2k.replace(k1=123.0)
    # loop = ideal is the continuous loop, which takes no loop.* parameter
    assert apply_parameters(sc, {"loop": "ideal"}).loop is None
    assert apply_parameters(sc, {"loop": "sampled"}).loop == fjrobots.RealisticLoop()
    with pytest.raises(InvalidParameterError, match="takes no loop"):
        apply_parameters(sc, {"loop": "ideal", "loop.rate": 2000.0})
    # the soft start is the scenario's, in either loop
    (half,) = parse_parameter("scenario.soft_start=0.5").values
    soft = apply_parameters(sc, {"loop": "ideal", "scenario.soft_start": half})
    assert soft.loop is None and soft.start.soft_start == 0.5


def test_sweep_writes_one_row_per_run_and_resumes(tmp_path):
    out = tmp_path / "s.csv"
    spec = SweepSpec(t_final=0.05, settle=0.02, axes=(
        parse_parameter("gains.k1=100,130"), parse_parameter("loop.rate=1000,2000")))  # fmt: skip
    seen = []
    c = run_sweep(spec, out, workers=0, progress=False, on_row=seen.append)
    assert c == {"total": 4, "skipped": 0, "ran": 4, "diverged": 0}
    got = rows(out)
    assert len(got) == 4 == len({r["key"] for r in got})
    assert {(float(r["gains.k1"]), float(r["loop.rate"])) for r in got} == {
        (100, 1000), (100, 2000), (130, 1000), (130, 2000)}  # fmt: skip
    # 0.05 s runs end in their transient: they reach t_final ("inaccurate", not a success)
    assert all(r["status"] in ("success", "inaccurate") and float(r["rms_tracking_error"]) > 0
               for r in got)  # fmt: skip
    # a bigger grid over the same file only runs the new points
    spec2 = SweepSpec(t_final=0.05, settle=0.02, axes=(
        parse_parameter("gains.k1=100,130,160"),
        parse_parameter("loop.rate=1000,2000")))  # fmt: skip
    assert run_sweep(spec2, out, workers=0, progress=False) == {"total": 6, "skipped": 4,
                                                                "ran": 2, "diverged": 0}
    assert rows(out)[:4] == got
    # another set of columns is refused
    spec3 = SweepSpec(t_final=0.05, axes=(parse_parameter("gains.k2=10"),))
    with pytest.raises(InvalidParameterError, match="other columns"):
        run_sweep(spec3, out, workers=0, progress=False)


def test_ideal_loop_is_the_continuous_loop(tmp_path):
    out = tmp_path / "i.csv"
    spec = SweepSpec(t_final=0.05, settle=0.02, axes=(parse_parameter("loop=ideal"),))
    run_sweep(spec, out, workers=0, progress=False)
    ideal = fjrobots.simulate(fjrobots.paper_scenario(t_final=0.05))
    m = fjrobots.simulation.summary_metrics(ideal, settle=0.02)
    assert float(rows(out)[0]["rms_tracking_error"]) == pytest.approx(m["rms_tracking_error"],
                                                                      rel=1e-12)
    spec = SweepSpec(t_final=0.05, axes=(parse_parameter("loop=ideal"),),
                     fixed={"loop.rate": 2000.0})  # fmt: skip
    run_sweep(spec, tmp_path / "j.csv", workers=0, progress=False)
    assert "takes no loop" in rows(tmp_path / "j.csv")[0]["message"]


def test_refused_and_diverged_runs_are_rows_not_crashes(tmp_path):
    """A design its pre-run check refuses (dsc at 250 Hz) and a run that diverges (the
    unchecked dsc-full-state at 250 Hz) are rows with their status; the others run on."""
    out = tmp_path / "f.csv"
    spec = SweepSpec(t_final=2.5, settle=2.0, axes=(parse_parameter("loop.rate=250,1000"),))
    assert run_sweep(spec, out, workers=0, progress=False)["diverged"] == 0
    r = {float(x["loop.rate"]): x for x in rows(out)}
    assert r[250.0]["success"] == "False" and r[250.0]["status"] == "refused"
    assert r[250.0]["message"].startswith("the gains fail the pre-run check")
    assert r[1000.0]["success"] == "True" and r[1000.0]["status"] == "success"
    spec = SweepSpec(t_final=0.2, settle=0.1, axes=(parse_parameter("loop.rate=250"),),
                     fixed={"loop.controller": "dsc-full-state"})  # fmt: skip
    c = run_sweep(spec, tmp_path / "g.csv", workers=0, progress=False)
    assert c == {"total": 1, "skipped": 0, "ran": 1, "diverged": 1}
    (row,) = rows(tmp_path / "g.csv")
    assert row["success"] == "False" and row["status"] == "diverged"
    assert "diverged at t =" in row["message"]
    assert "the pre-run check does not cover the controller 'dsc-full-state'" in row["warnings"]


def test_killed_sweep_loses_no_finished_row_and_resumes(tmp_path):
    """Kill a real sweep (SIGKILL, worker processes included) after two rows, cut its last
    row in half as a kill mid-write would, resume: every run is there exactly once and the
    rows finished before the kill are unchanged."""
    out = tmp_path / "k.csv"
    params = ["-p", "gains.k1=100,115,130,145,160,175", "--t-final", "0.3", "--settle", "0.1"]
    cmd = [sys.executable, "-m", "fjrobots", "sweep", *params, "--workers", "1", "--quiet",
           "--out", str(out)]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            if out.exists() and len(out.read_text().splitlines()) >= 3:  # header + 2 rows
                break
            time.sleep(0.05)
        assert proc.poll() is None, proc.stderr.read().decode()
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the sweep and its worker, started here
        proc.wait()
    before = rows(out)
    assert 2 <= len(before) < 6
    with open(out, "a") as f:
        f.write('"{""gains.k1"": 175.0}",175.0,Tr')  # a row cut short by the kill
    assert main(["sweep", *params, "--workers", "0", "--quiet", "--out", str(out)]) == 0
    after = rows(out)
    assert after[: len(before)] == before
    keys = [r["key"] for r in after]
    assert len(keys) == 6 == len(set(keys))
    assert set(keys) == {run_key({"gains.k1": float(k)}) for k in (100, 115, 130, 145, 160, 175)}


def test_cli_sweep_bad_input(tmp_path, capsys):
    assert main(["sweep", "--out", str(tmp_path / "x.csv")]) == 2
    assert "give at least one -p" in capsys.readouterr().err
    assert main(["sweep", "-p", "gains.k1=1", "--workers", "-1", "--out",
                 str(tmp_path / "x.csv")]) == 2  # fmt: skip
    assert "workers is -1" in capsys.readouterr().err


def test_sweep_on_a_dask_cluster_writes_rows_and_resumes(tmp_path):
    """The same table and the same resume on a Dask LocalCluster (in-process workers), both
    through the API (a cluster object) and the CLI (its scheduler address)."""
    distributed = pytest.importorskip("distributed")
    out = tmp_path / "d.csv"
    axes = (parse_parameter("gains.k1=100,130"),)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:  # fmt: skip
        spec = SweepSpec(t_final=0.05, settle=0.02, axes=axes)
        c = run_sweep(spec, out, progress=False, dask=cluster)
        assert c == {"total": 2, "skipped": 0, "ran": 2, "diverged": 0}
        got = rows(out)
        assert {float(r["gains.k1"]) for r in got} == {100.0, 130.0}
        assert all(r["status"] in ("success", "inaccurate")  # reached t_final (0.05 s)
                   and float(r["rms_tracking_error"]) > 0 for r in got)  # fmt: skip
        # the same rows as in this process
        local = tmp_path / "l.csv"
        run_sweep(spec, local, workers=0, progress=False)
        by_key = {r["key"]: r["rms_tracking_error"] for r in rows(local)}
        assert {r["key"]: r["rms_tracking_error"] for r in got} == by_key
        # resume through the CLI with the scheduler's address: only the new point runs
        assert main(["sweep", "-p", "gains.k1=100,130,160", "--t-final", "0.05", "--settle",
                     "0.02", "--dask", cluster.scheduler_address, "--quiet",
                     "--out", str(out)]) == 0  # fmt: skip
    got2 = rows(out)
    assert got2[:2] == got and len(got2) == 3
    assert float(got2[2]["gains.k1"]) == 160.0


def test_dask_option_without_dask_installed(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    out = tmp_path / "n.csv"
    assert main(["sweep", "-p", "gains.k1=100", "--dask", "tcp://127.0.0.1:8786",
                 "--out", str(out)]) == 2  # fmt: skip
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "fjrobots: error:" in err
    assert "pip install 'fjrobots[cluster]'" in err
    assert not out.exists()

"""The leaderboard: a tiny grid (the pendulum, two entries, two seeds, 60-step episodes,
with and without a feedback noise) through the CLI; its rows against the harness, the
cache, resuming, failures, the Dask backend and the argument checks."""
import csv
import math
import stat

import numpy as np
import pytest

from assm_gym.metrics import relative_ise
from controllers import Controller, ZeroInput, run_episode
from leaderboard import backends, cli, entries
from leaderboard.entries import Entry, make_controller
from leaderboard.reports import add_relative_ise

ENV = "assm_gym/DoublePendulum-Track-v0"
STEPS = 60
GRID = ["--envs", "DoublePendulum-Track-v0", "--controllers", "zero-input", "quasi-static-pd",
        "--seeds", "0", "1", "--max-steps", str(STEPS)]
NOISE = 0.02  # [rad], a bound for the test only (the paper ran no noise on the pendulum)
# entries x (one seed without noise: the fixed track repeats itself; both seeds with noise)
N_EPISODES = 2 * (1 + 2)
# the harness's scores that do not depend on the wall clock
SCORES = ["ise", "normalised_ise", "rmse", "violation_ratio", "max_violation", "tube_fraction",
          "sync_tube_fraction", "n_clipped", "completed"]


@pytest.fixture
def counted(monkeypatch):
    """Count the episodes the local backend runs (joblib with n_jobs=1 runs in-process)."""
    calls = []
    real = backends.run_job

    def run_job(job):
        calls.append(job)
        return real(job)

    monkeypatch.setattr(backends, "run_job", run_job)
    monkeypatch.setitem(entries.NOISE, ENV, NOISE)
    return calls


def _rows(path):
    return list(csv.DictReader(path.open()))


def _grid(tmp_path, *extra):
    out = tmp_path / "out"
    assert cli.main(GRID + ["--out", str(out), *extra]) == 0
    return out


def test_tiny_grid_writes_every_output_and_rows_equal_the_harness(tmp_path, counted):
    out = _grid(tmp_path)
    assert len(counted) == N_EPISODES
    rows = _rows(out / "episodes.csv")
    assert len(rows) == N_EPISODES
    assert {(r["controller"], r["seed"], r["noise"]) for r in rows} == {
        (c, s, n) for c in ("zero-input", "quasi-static-pd")
        for s, n in (("0", "none"), ("0", "paper"), ("1", "paper"))}
    for column in ["controller", "env_id", "seed", "noise", "ise", "relative_ise",
                   "relative_ise_zero", "violation_ratio", "max_violation", "tube_fraction",
                   "solve_ms_median", "solve_ms_p95", "privileged", "status", "error"]:
        assert column in rows[0]
    zero = {(r["seed"], r["noise"]): float(r["ise"]) for r in rows if r["controller"] == "zero-input"}
    for r in rows:
        assert r["status"] == "ok" and r["error"] == ""
        assert r["privileged"] == str(r["controller"] == "quasi-static-pd")  # reads the statics
        bound = NOISE if r["noise"] == "paper" else 0.0
        assert float(r["noise_bound"]) == bound
        result = run_episode(make_controller(r["controller"], ENV), ENV, seed=int(r["seed"]),
                             env_kwargs={"feedback_noise": bound, "max_episode_steps": STEPS})
        for key in SCORES:
            assert float(r[key]) == pytest.approx(float(result.metrics[key]), rel=1e-12, abs=0), key
        assert math.isnan(float(r["relative_ise"]))  # no aSSM in this grid
        assert float(r["relative_ise_zero"]) == pytest.approx(
            relative_ise(float(r["ise"]), zero[r["seed"], r["noise"]]), rel=1e-12)
        assert 0 <= float(r["solve_ms_median"]) <= float(r["solve_ms_p95"])
    # the noise reaches the controller: the PD's episodes differ with it, not zero input's
    pd = {(r["seed"], r["noise"]): float(r["ise"]) for r in rows if r["controller"] == "quasi-static-pd"}
    assert pd["0", "paper"] != pd["0", "none"] and zero["0", "paper"] == zero["0", "none"]

    cells = _rows(out / "leaderboard.csv")
    assert len(cells) == 4 and all(c["n_seeds"] == c["n_ok"] == ("2" if c["noise"] == "paper" else "1")
                                   for c in cells)
    for c in cells:
        ises = [float(r["ise"]) for r in rows
                if (r["controller"], r["noise"]) == (c["controller"], c["noise"])]
        assert float(c["ise_median"]) == pytest.approx(np.median(ises), rel=1e-12)
        assert float(c["ise_q25"]) <= float(c["ise_median"]) <= float(c["ise_q75"])
    md = (out / "leaderboard.md").read_text()
    assert "## DoublePendulum-Track-v0" in md and "bound 0.02 rad" in md
    table = md.split("Feedback noise: none")[1]
    assert table.index("`quasi-static-pd`") < table.index("`zero-input`")  # ranked by ISE
    pngs = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert pngs == ["DoublePendulum-Track-v0-pareto.png", "DoublePendulum-Track-v0-paths-paper-noise.png",
                    "DoublePendulum-Track-v0-paths.png", "DoublePendulum-Track-v0-relative-ise.png"]
    written = list((out / "figures").glob("*.png")) + list(out.glob("*.*"))
    for p in written + list((out / "cache").rglob("*.pkl")):
        assert stat.S_IMODE(p.stat().st_mode) == 0o644, p
    for p in (out / "figures").glob("*.png"):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and f"figures/{p.name}" in md
    assert not list(out.rglob("*.tmp"))

    # a second run hits the cache: no episode runs and the outputs are the same
    before = (out / "episodes.csv").read_bytes()
    counted.clear()
    _grid(tmp_path)
    assert counted == [] and (out / "episodes.csv").read_bytes() == before


def test_interrupted_run_resumes(tmp_path, counted, monkeypatch):
    real = backends.run_job

    def interrupted(job):
        if len(counted) == 3:
            raise KeyboardInterrupt
        return real(job)

    monkeypatch.setattr(backends, "run_job", interrupted)
    assert cli.main(GRID + ["--out", str(tmp_path)]) == 130
    assert len(list((tmp_path / "cache").rglob("*.pkl"))) == 3
    assert not (tmp_path / "episodes.csv").exists()  # no half set of outputs
    monkeypatch.setattr(backends, "run_job", real)  # the counting one
    counted.clear()
    assert cli.main(GRID + ["--out", str(tmp_path)]) == 0
    assert len(counted) == N_EPISODES - 3
    assert len(_rows(tmp_path / "episodes.csv")) == N_EPISODES


class _Raises(Controller):
    name = "raises"

    def act(self, obs, info):
        raise RuntimeError("solver exploded")


class _NaN(Controller):
    name = "nan"

    def act(self, obs, info):
        return np.full(self.spec.n_u, np.nan)


def test_broken_controllers_are_failed_rows(tmp_path, counted, monkeypatch):
    monkeypatch.setitem(entries.ENTRIES, "raises", Entry("raises", lambda e: _Raises(), (ENV,)))
    monkeypatch.setitem(entries.ENTRIES, "nan", Entry("nan", lambda e: _NaN(), (ENV,)))
    # an entry that claims to read the simulator while its controller does not
    monkeypatch.setitem(entries.ENTRIES, "liar", Entry("liar", lambda e: ZeroInput(), (ENV,),
                                                       privileged=True))
    assert cli.main(["--envs", ENV, "--controllers", "raises", "zero-input", "nan", "liar",
                     "--seeds", "0", "--noise", "none", "--max-steps", "20",
                     "--out", str(tmp_path)]) == 0
    rows = {r["controller"]: r for r in _rows(tmp_path / "episodes.csv")}
    assert rows["zero-input"]["status"] == "ok" and float(rows["zero-input"]["ise"]) > 0
    assert rows["raises"]["status"] == "error" and "RuntimeError: solver exploded" in rows["raises"]["error"]
    assert rows["nan"]["status"] == "error" and "finite" in rows["nan"]["error"]
    assert rows["liar"]["status"] == "error" and "privileged=True" in rows["liar"]["error"]
    cells = {c["controller"]: c for c in _rows(tmp_path / "leaderboard.csv")}
    assert cells["raises"]["n_ok"] == "0" and math.isnan(float(cells["raises"]["ise_median"]))
    md = (tmp_path / "leaderboard.md").read_text()
    assert "`raises` failed: RuntimeError: solver exploded" in md
    # the failure is stored; --retry-failed runs exactly the failed episodes again
    counted.clear()
    assert cli.main(["--envs", ENV, "--controllers", "raises", "zero-input", "nan", "liar",
                     "--seeds", "0", "--noise", "none", "--max-steps", "20",
                     "--out", str(tmp_path), "--retry-failed"]) == 0
    assert sorted(j.entry.name for j in counted) == ["liar", "nan", "raises"]


def test_dask_backend_gives_the_same_rows(tmp_path, counted):
    distributed = pytest.importorskip("distributed")
    local = _rows(_grid(tmp_path / "local") / "episodes.csv")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        out = tmp_path / "dask"
        assert cli.main(GRID + ["--out", str(out), "--backend", "dask",
                                "--scheduler", cluster.scheduler_address]) == 0
    dask = _rows(out / "episodes.csv")
    volatile = {"solve_ms_median", "solve_ms_mean", "solve_ms_p95", "wall_s"}
    assert [{k: v for k, v in r.items() if k not in volatile} for r in dask] == \
           [{k: v for k, v in r.items() if k not in volatile} for r in local]


@pytest.mark.parametrize("argv, message", [
    (["--envs", "DoublePendulum-Track-v0", "Nope-v0"], "unknown env id(s) ['Nope-v0']"),
    (["--controllers", "zero-input", "nope"], "unknown controller(s) ['nope']"),
    (["--n-jobs", "0"], "--n-jobs must be >= 1"),
    (["--seeds", "-1"], "seeds must be >= 0"),
    (["--max-steps", "0"], "--max-steps must be >= 1"),
    (["--backend", "dask"], "--backend dask needs --scheduler"),
    (["--scheduler", "tcp://x:1"], "--scheduler is for --backend dask"),
    (["--quick", "--full"], "not allowed with argument"),
    (["--backend", "dask", "--scheduler", "tcp://127.0.0.1:1"], "cannot reach the Dask scheduler"),
])
def test_bad_arguments_fail_before_any_episode(tmp_path, counted, capsys, argv, message):
    with pytest.raises(SystemExit) as exit_:
        cli.main(argv + ["--out", str(tmp_path)])
    assert exit_.value.code == 2 and message in capsys.readouterr().err
    assert counted == []


def test_unwritable_output_folder_fails_before_any_episode(tmp_path, counted, capsys):
    (tmp_path / "file").write_text("")
    with pytest.raises(SystemExit):
        cli.main(GRID + ["--out", str(tmp_path / "file" / "out")])
    assert "cannot write the output folder" in capsys.readouterr().err and counted == []


def test_relative_ise_against_the_assm_and_zero_input_episode_by_episode():
    def row(name, seed, ise, status="ok"):
        return {"controller": name, "env_id": ENV, "seed": seed, "noise": "none",
                "max_steps": "", "status": status, "ise": ise}

    rows = add_relative_ise([row("assm-mpc", 0, 2.0), row("zero-input", 0, 8.0), row("x", 0, 4.0),
                             row("assm-mpc", 1, 1.0, "error"), row("x", 1, 4.0)])
    x0, x1 = rows[2], rows[4]
    assert x0["relative_ise"] == 2.0 and x0["relative_ise_zero"] == 0.5
    assert rows[0]["relative_ise"] == 1.0 and rows[1]["relative_ise"] == 4.0
    assert math.isnan(x1["relative_ise"]) and math.isnan(x1["relative_ise_zero"])  # failed / missing

"""The leaderboard: a tiny grid (the pendulum, two entries, two seeds, 60-step episodes,
with and without a feedback noise) through the CLI; its rows against the harness, the
cache, resuming, failures, the Dask backend and the argument checks; the reference a run
only reads and compares with, the output set written as a whole, and what the grid says
it left out (dropped seeds, unsupported pairs)."""
import csv
import math
import shutil
import stat
from pathlib import Path

import numpy as np
import pytest

from assm_gym.metrics import relative_ise
from controllers import Controller, QuasiStaticPD, ZeroInput, run_episode
from leaderboard import backends, cli, entries, outputs, reference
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
def counted(counted, monkeypatch):
    """The shared episode counter (tests/conftest.py), with this module's test env given
    a feedback-noise bound."""
    monkeypatch.setitem(entries.NOISE, ENV, NOISE)
    return counted


@pytest.fixture(autouse=True)
def own_reference(tmp_path, monkeypatch):
    """Every test reads (and may write) a reference of its own, never the committed one."""
    folder = tmp_path / "reference"
    monkeypatch.setattr(reference, "REFERENCE", folder)
    return folder


def _rows(path):
    return list(csv.DictReader(path.open()))


def _io(tmp_path, out="out"):
    """--out and --cache inside the test's folder (never the package's output folder)."""
    return ["--out", str(tmp_path / out), "--cache", str(tmp_path / "cache")]


def _grid(tmp_path, *extra):
    assert cli.main(GRID + _io(tmp_path) + list(extra)) == 0
    return tmp_path / "out"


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
    # the header says that seed 1 did not run without noise on this fixed track
    assert "Seed 1 dropped on DoublePendulum-Track-v0 without noise" in md.split("Per track")[0]
    table = md.split("Feedback noise: none")[1]
    assert table.index("`quasi-static-pd`") < table.index("`zero-input`")  # ranked by ISE
    pngs = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert pngs == ["DoublePendulum-Track-v0-pareto.png", "DoublePendulum-Track-v0-paths-paper-noise.png",
                    "DoublePendulum-Track-v0-paths.png", "DoublePendulum-Track-v0-relative-ise.png"]
    written = list((out / "figures").glob("*.png")) + list(out.glob("*.*"))
    for p in written + list((tmp_path / "cache").rglob("*.pkl")):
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
    assert cli.main(GRID + _io(tmp_path)) == 130
    assert len(list((tmp_path / "cache").rglob("*.pkl"))) == 3
    assert not (tmp_path / "out").exists()  # no half set of outputs
    monkeypatch.setattr(backends, "run_job", real)  # the counting one
    counted.clear()
    assert cli.main(GRID + _io(tmp_path)) == 0
    assert len(counted) == N_EPISODES - 3
    assert len(_rows(tmp_path / "out" / "episodes.csv")) == N_EPISODES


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
    argv = ["--envs", ENV, "--controllers", "raises", "zero-input", "nan", "liar", "--seeds", "0",
            "--noise", "none", "--max-steps", "20"] + _io(tmp_path)
    assert cli.main(argv) == 1                 # 3 failed episodes; every table still written
    out = tmp_path / "out"
    rows = {r["controller"]: r for r in _rows(out / "episodes.csv")}
    assert rows["zero-input"]["status"] == "ok" and float(rows["zero-input"]["ise"]) > 0
    assert rows["raises"]["status"] == "failed" and "RuntimeError: solver exploded" in rows["raises"]["error"]
    assert rows["nan"]["status"] == "failed" and "finite" in rows["nan"]["error"]
    assert rows["liar"]["status"] == "failed" and "privileged=True" in rows["liar"]["error"]
    cells = {c["controller"]: c for c in _rows(out / "leaderboard.csv")}
    assert cells["raises"]["n_ok"] == "0" and math.isnan(float(cells["raises"]["ise_median"]))
    md = (out / "leaderboard.md").read_text()
    assert "`raises` failed: RuntimeError: solver exploded" in md
    # the failure is stored; --retry-failed runs exactly the failed episodes again
    counted.clear()
    assert cli.main(argv + ["--retry-failed"]) == 1          # they fail again
    assert sorted(j.entry.name for j in counted) == ["liar", "nan", "raises"]


def test_worker_processes_give_the_same_rows_to_the_bit(tmp_path):
    """``make leaderboard`` runs --n-jobs 2 (loky processes): every episode's figures equal
    to the bit to those of one in-process run (timings aside), with the aSSM MPC among them."""
    grid = ["--envs", "DoublePendulum-Track-v0", "DoublePendulum-Random-v0", "--controllers",
            "zero-input", "assm-mpc", "koopman-mpc", "--seeds", "0", "1", "--max-steps", str(STEPS)]
    runs = {}
    for jobs in ("1", "2"):
        assert cli.main(grid + _io(tmp_path / jobs) + ["--n-jobs", jobs]) == 0
        runs[jobs] = _rows(tmp_path / jobs / "out" / "episodes.csv")
    volatile = {"solve_ms_median", "solve_ms_mean", "solve_ms_p95", "wall_s"}
    key = lambda r: (r["controller"], r["env_id"], r["seed"], r["noise"])      # noqa: E731
    one, two = ([{k: v for k, v in r.items() if k not in volatile} for r in sorted(runs[j], key=key)]
                for j in ("1", "2"))
    assert len(one) == 9 and one == two     # the fixed track's seed 1 repeats seed 0: dropped


def test_dask_backend_gives_the_same_rows(tmp_path, counted):
    distributed = pytest.importorskip("distributed")
    local = _rows(_grid(tmp_path / "local") / "episodes.csv")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        assert cli.main(GRID + _io(tmp_path / "dask") + [
            "--backend", "dask", "--scheduler", cluster.scheduler_address]) == 0
    dask = _rows(tmp_path / "dask" / "out" / "episodes.csv")
    volatile = {"solve_ms_median", "solve_ms_mean", "solve_ms_p95", "wall_s"}
    assert [{k: v for k, v in r.items() if k not in volatile} for r in dask] == \
           [{k: v for k, v in r.items() if k not in volatile} for r in local]


@pytest.mark.parametrize("argv, message", [
    (["--envs", "DoublePendulum-Track-v0", "Nope-v0"], "unknown env id(s) ['Nope-v0']"),
    (["--controllers", "zero-input", "nope"], "unknown controller(s) ['nope']"),
    (["--n-jobs", "0"], "argument --n-jobs: a count >= 1, or -1 for every core; got '0'"),
    (["--seeds", "-1"], "seeds must be >= 0"),
    (["--max-steps", "0"], "--max-steps must be >= 1"),
    (["--backend", "dask"], "--backend dask needs --scheduler"),
    (["--scheduler", "tcp://x:1"], "--scheduler is for --backend dask"),
    (["--quick", "--full"], "not allowed with argument"),
    (["--backend", "dask", "--scheduler", "tcp://127.0.0.1:1"], "cannot reach the Dask scheduler"),
    (["--update-reference"], "--update-reference writes the reference of --quick or --full"),
    (["--quick", "--update-reference", "--seeds", "1"], "not with --seeds"),
    (["--full", "--update-reference", "--max-steps", "5"], "not with --max-steps"),
    (["--rtol", "-1"], "--rtol must be >= 0"),
    (["--controllers", "quasi-static-pd", "--envs", "Trunk-Figure8-v0"],
     "quasi-static-pd does not run on the trunk; it runs on the double_pendulum, short_arm, "
     "long_arm: DoublePendulum-Track-v0"),
])
def test_bad_arguments_fail_before_any_episode(tmp_path, counted, capsys, argv, message):
    with pytest.raises(SystemExit) as exit_:
        cli.main(argv + _io(tmp_path))
    assert exit_.value.code == 2 and message in capsys.readouterr().err
    assert counted == []


def test_unwritable_output_folder_fails_before_any_episode(tmp_path, counted, capsys):
    (tmp_path / "file").write_text("")
    with pytest.raises(SystemExit):
        cli.main(GRID + ["--out", str(tmp_path / "file" / "out"), "--cache", str(tmp_path / "c")])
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


# -- the reference: read by every run, written only by --update-reference -----------------

def _snapshot(folder):
    return {p.relative_to(folder): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_a_run_compares_with_the_reference_and_never_writes_it(tmp_path, counted, own_reference,
                                                              capsys):
    out = _grid(tmp_path)
    assert "not compared: no reference" in capsys.readouterr().out
    ref = own_reference / "full"  # a custom run compares with the full grid's reference
    shutil.copytree(out, ref)
    before = _snapshot(own_reference)
    _grid(tmp_path)
    printed = capsys.readouterr().out
    assert f"reproduced: the {N_EPISODES} episodes this run shares with the reference agree" in printed
    assert "reproduced" in (tmp_path / "out" / "reproduction.txt").read_text()
    assert _snapshot(own_reference) == before  # the run did not touch the reference

    # a reference ISE 0.5% off is within the default tolerance (1%), not within 0.1%
    rows = _rows(ref / "episodes.csv")
    cell = [r for r in rows if r["controller"] == "quasi-static-pd" and r["noise"] == "paper"]
    run = np.median([float(r["ise"]) for r in cell])
    pd = cell[0]
    pd["ise"] = repr(float(pd["ise"]) * 1.005)
    change = 100 * (run / np.median([float(r["ise"]) for r in cell]) - 1)  # the cell's medians
    with (ref / "episodes.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    _grid(tmp_path)
    assert "\nreproduced:" in capsys.readouterr().out
    _grid(tmp_path, "--rtol", "1e-3")
    printed = capsys.readouterr().out
    assert "NOT reproduced: 1 of 4 table cells differ" in printed
    line = next(x for x in printed.splitlines() if "| quasi-static-pd |" in x)
    assert "DoublePendulum-Track-v0 | quasi-static-pd | noise paper: ise" in line
    assert line.endswith(f"({change:+.1f}%) (seed {pd['seed']})") and change < 0


def test_update_reference_writes_the_modes_reference_as_a_whole(tmp_path, counted, own_reference,
                                                                monkeypatch, capsys):
    """--quick --update-reference on a quick grid cut down to two cheap entries on the
    pendulum (full-length episodes: --update-reference takes no --max-steps)."""
    monkeypatch.setattr(cli, "QUICK_ENVS", (ENV,))
    monkeypatch.setattr(cli, "ENTRIES", {n: entries.ENTRIES[n] for n in ("zero-input", "quasi-static-pd")})
    argv = ["--quick", "--update-reference"] + _io(tmp_path)
    assert cli.main(argv) == 0
    assert "not compared: no reference" in capsys.readouterr().out
    ref, out = own_reference / "quick", tmp_path / "out"
    assert _snapshot(ref) == {k: v for k, v in _snapshot(out).items() if str(k) != "reproduction.txt"}
    assert "--update-reference" in (ref / "leaderboard.md").read_text()
    counted.clear()
    assert cli.main(["--quick"] + _io(tmp_path)) == 0  # the same grid, from the cache
    assert counted == [] and "\nreproduced: the 4 episodes" in capsys.readouterr().out


@pytest.mark.parametrize("where", ["reference", "foreign"])
def test_out_must_not_be_the_reference_or_a_foreign_folder(tmp_path, counted, own_reference,
                                                           capsys, where):
    folder = own_reference / "full" if where == "reference" else tmp_path / "mine"
    folder.mkdir(parents=True)
    (folder / "notes.txt").write_text("mine")
    with pytest.raises(SystemExit):
        cli.main(GRID + ["--out", str(folder), "--cache", str(tmp_path / "cache")])
    err = capsys.readouterr().err
    assert ("inside the reference" if where == "reference" else "holds files but no leaderboard.md") in err
    assert counted == [] and (folder / "notes.txt").read_text() == "mine"


def test_the_output_set_is_replaced_as_a_whole(tmp_path, counted, monkeypatch):
    out = _grid(tmp_path)
    stale = out / "figures" / "Old-v0-paths.png"
    stale.write_bytes(b"old")
    before = _snapshot(out)
    real, written = outputs.atomic_write, []

    def interrupted(path, data):
        if len(written) == 3:
            raise KeyboardInterrupt
        written.append(path)
        real(path, data)

    monkeypatch.setattr(outputs, "atomic_write", interrupted)
    with pytest.raises(KeyboardInterrupt):
        _grid(tmp_path)
    assert _snapshot(out) == before  # the previous set, whole; no new file mixed in
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary folder left
    monkeypatch.setattr(outputs, "atomic_write", real)
    _grid(tmp_path)
    assert not stale.exists() and (out / "leaderboard.md").is_file()
    assert stat.S_IMODE(out.stat().st_mode) == 0o755


# -- what the grid says it did ---------------------------------------------------------------

class _TrunkOnly(ZeroInput):
    name = "trunk-only"
    robots = ("trunk",)


def test_an_unsupported_robot_raises_at_once_with_the_supported_ones():
    with pytest.raises(ValueError, match="does not support the trunk of assm_gym/Trunk-Figure8-v0; "
                                         "it supports: double_pendulum, short_arm, long_arm"):
        run_episode(QuasiStaticPD(), "assm_gym/Trunk-Figure8-v0")
    import gymnasium as gym
    env = gym.make(ENV)
    with pytest.raises(ValueError, match="does not support the double_pendulum of .*it supports: trunk"):
        run_episode(_TrunkOnly(), env)
    env.close()
    assert run_episode(ZeroInput(), ENV, env_kwargs={"max_episode_steps": 3}).metrics["completed"] > 0


def test_the_grid_notes_what_it_leaves_out(tmp_path, capsys):
    # a controller that runs on the trunk but not on one of the requested trunk envs: a note
    args, jobs, notes = cli._arguments(["--controllers", "assm-mpc-4d", "zero-input", "--envs",
                                        "Trunk-Figure8-v0", "Trunk-Pacman-v0", "--seeds", "0", "3",
                                        "--noise", "none"] + _io(tmp_path))
    assert {(j.entry.name, j.env_id.split("/")[-1]) for j in jobs} == {
        ("assm-mpc-4d", "Trunk-Figure8-v0"), ("zero-input", "Trunk-Figure8-v0"),
        ("zero-input", "Trunk-Pacman-v0")}
    assert {j.seed for j in jobs} == {0}
    assert any(n.startswith("note: assm-mpc-4d does not run on Trunk-Pacman-v0") for n in notes)
    dropped = [n for n in notes if "seed 3 dropped on" in n]  # one note for both tracks
    assert len(dropped) == 1 and "on Trunk-Figure8-v0, Trunk-Pacman-v0 without noise" in dropped[0]
    assert dropped[0] in capsys.readouterr().err


def test_generalisation_grid_runs_every_entry_on_its_robots_random_envs(tmp_path):
    _, jobs, _ = cli._arguments(["--generalisation"] + _io(tmp_path))
    assert {j.seed for j in jobs} == set(entries.GENERALISATION_SEEDS) == set(range(200, 210))
    assert {j.env_id for j in jobs} == set(entries.RANDOM_ENVS.values())
    pairs = {(j.entry.name, j.env_id) for j in jobs}
    assert ("assm-mpc", "assm_gym/Trunk-Random-v0") in pairs
    assert ("quasi-static-pd", "assm_gym/Trunk-Random-v0") not in pairs  # not a trunk entry
    assert ("assm-mpc-4d", "assm_gym/Trunk-Random-v0") not in pairs      # planar tracks only
    assert len(jobs) == 10 * len(pairs) and all(j.noise == "none" for j in jobs)
    _, full, _ = cli._arguments(["--full"] + _io(tmp_path))
    assert set(jobs) <= set(full) and any(j.seed in entries.FULL_SEEDS for j in full)


def test_generalisation_table_and_box_plot(tmp_path):
    env = "DoublePendulum-Random-v0"
    assert cli.main(["--generalisation", "--envs", env, "--controllers", "zero-input",
                     "quasi-static-pd", "--seeds", "200", "201", "--max-steps", "30"]
                    + _io(tmp_path)) == 0
    out = tmp_path / "out"
    md = (out / "leaderboard.md").read_text()
    table = md.split("## Generalisation")[1]
    assert f"### double_pendulum: {env}, seeds 200-201" in table
    assert "Per track" not in md  # no track table in a generalisation-only run
    rows = [r for r in _rows(out / "episodes.csv") if r["controller"] == "quasi-static-pd"]
    rel = sorted(float(r["relative_ise_zero"]) for r in rows)
    assert f"| `quasi-static-pd` | - | {rel[0] + (rel[1] - rel[0]) / 2:.3g} [" in table
    assert (out / "figures" / f"{env}-generalisation.png").read_bytes()[:4] == b"\x89PNG"
    assert f"figures/{env}-generalisation.png" in table


def test_one_colour_per_entry_in_every_figure():
    from leaderboard import plots
    every = plots.colors(entries.ENTRIES, known=entries.ENTRIES)
    assert len(set(every.values())) == len(entries.ENTRIES)  # no two entries share one
    some = plots.colors(["sac-rl", "zero-input", "mine"], known=entries.ENTRIES)
    assert some["sac-rl"] == every["sac-rl"] and some["zero-input"] == every["zero-input"]
    assert some["mine"] not in {some["sac-rl"], some["zero-input"]}


def test_jobs_run_longest_first_by_the_references_wall_times(own_reference):
    """#29 item 2: the scheduler hands out the slowest episodes first (TPWL on the trunk
    took 23 s an episode in the committed reference, zero input on the pendulum 1.5 s),
    so no worker is left alone with a long one at the end."""
    import leaderboard
    from leaderboard.backends import expected_seconds, longest_first
    committed = Path(leaderboard.__file__).parent / "reference" / "full" / "episodes.csv"
    (own_reference / "full").mkdir(parents=True)
    shutil.copy(committed, own_reference / "full" / "episodes.csv")
    from leaderboard.entries import ENTRIES
    from leaderboard.grid import Job
    quick = Job(ENTRIES["zero-input"], "assm_gym/DoublePendulum-Track-v0", 0, "none", 0.0)
    slow = Job(ENTRIES["tpwl"], "assm_gym/Trunk-Figure8-v0", 0, "none", 0.0)
    mid = Job(ENTRIES["assm-mpc"], "assm_gym/Trunk-Figure8-v0", 0, "none", 0.0)
    t = expected_seconds([quick, slow, mid])
    assert t[1] > t[2] > t[0] > 0
    assert longest_first([quick, mid, slow]) == [slow, mid, quick]
    (own_reference / "full" / "episodes.csv").unlink()       # no reference: 5 s each, order kept
    assert expected_seconds([quick, slow]) == [5.0, 5.0]
    assert longest_first([quick, mid, slow]) == [quick, mid, slow]

"""The leaderboard's mismatch condition (leaderboard/mismatch.py): its episodes, cache
keys, tables and figure, through the CLI on a tiny grid (the pendulum, 40-step episodes)."""
import csv
import math

import gymnasium as gym
import pytest

from leaderboard import cli, mismatch, reference
from leaderboard.cache import episode_key
from leaderboard.entries import ENTRIES, TRACKS, default_envs
from leaderboard.grid import Job, run_job

ENV = "assm_gym/DoublePendulum-Track-v0"


@pytest.fixture(autouse=True)
def own_reference(tmp_path, monkeypatch):
    monkeypatch.setattr(reference, "REFERENCE", tmp_path / "reference")


def _io(tmp_path):
    return ["--out", str(tmp_path / "out"), "--cache", str(tmp_path / "cache")]


def test_every_robot_has_default_ranges_inside_its_valid_ones():
    from assm_gym.robots import ROBOTS, make_robot
    assert set(mismatch.RANGES) == set(ROBOTS)
    for robot, spec in mismatch.RANGES.items():
        r = make_robot(robot)
        table = r.physical_parameters()
        for name, w in spec.items():
            p = table[name]
            assert 0 < w < 1 and p.low <= p.nominal * (1 - w) and p.nominal * (1 + w) <= p.high


def test_jobs_draw_k_robots_per_track_the_same_for_every_entry():
    entries = [ENTRIES["zero-input"], ENTRIES["koopman-lqr"]]
    envs = [ENV, "assm_gym/DoublePendulum-Random-v0", "assm_gym/ShortArm-Trifolium-v0"]
    jobs = mismatch.jobs(entries, envs, [0, 1, 2], draws=3)
    # the random-target env is not a track; a fixed track runs its first seed only
    assert {j.env_id for j in jobs} == {ENV, "assm_gym/ShortArm-Trifolium-v0"}
    assert len(jobs) == 2 * 2 * 3 and {j.seed for j in jobs} == {0}
    assert {j.robot_seed for j in jobs} == {(0, 0), (0, 1), (0, 2)}
    assert {j.noise for j in jobs} == {"mismatch-0", "mismatch-1", "mismatch-2"}
    assert all(dict(j.randomize) == mismatch.RANGES[mismatch.robot_of(j.env_id)] for j in jobs)
    # cache keys: distinct per draw, and a nominal job's key is what it was (max_steps only)
    keys = {episode_key(j.entry, j.env_id, j.seed, j.noise_bound, j.options) for j in jobs}
    assert len(keys) == len(jobs)
    nominal = Job(entries[0], ENV, 0, "none", 0.0)
    assert nominal.options == {"max_steps": None}
    assert episode_key(nominal.entry, ENV, 0, 0.0, nominal.options) not in keys
    assert set(mismatch.nominal_jobs(jobs)) == {Job(e, t, 0, "none", 0.0) for e in entries
                                               for t in (ENV, "assm_gym/ShortArm-Trifolium-v0")}


def test_full_holds_the_mismatch_condition_of_every_track(tmp_path):
    _, full, _ = cli._arguments(["--full"] + _io(tmp_path))
    mm = [j for j in full if mismatch.is_mismatch(j.noise)]
    pairs = {(j.entry.name, j.env_id) for j in mm}
    assert pairs == {(e.name, t) for e in ENTRIES.values() for t in e.envs if t in TRACKS}
    assert len(mm) == mismatch.DRAWS * len(pairs)
    assert {j.env_id for j in mm} == set(default_envs())          # every track
    _, alone, _ = cli._arguments(["--mismatch", "--draws", "2"] + _io(tmp_path))
    assert len([j for j in alone if mismatch.is_mismatch(j.noise)]) == 2 * len(pairs)
    assert {(j.entry.name, j.env_id) for j in alone if j.noise == "none"} == pairs
    with pytest.raises(SystemExit):
        cli._arguments(["--mismatch", "--draws", "0"] + _io(tmp_path))
    _, nominal, _ = cli._arguments(["--full", "--no-mismatch"] + _io(tmp_path))
    assert set(nominal) == {j for j in full if not mismatch.is_mismatch(j.noise)}
    for bad in (["--mismatch", "--no-mismatch"], ["--full", "--no-mismatch", "--update-reference"]):
        with pytest.raises(SystemExit):
            cli._arguments(bad + _io(tmp_path))


def test_a_mismatch_episode_records_its_drawn_robot():
    job = mismatch.jobs([ENTRIES["zero-input"]], [ENV], [0], draws=2, max_steps=10)[1]
    row = run_job(job)["row"]
    env = gym.make(ENV, randomize=mismatch.RANGES["double_pendulum"])
    drawn = env.reset(seed=0, options={"robot_seed": (0, 1)})[1]["physical"]
    assert {k: row[f"physical_{k}"] for k in drawn} == drawn
    assert row["status"] == "ok" and row["noise"] == "mismatch-1" and drawn["m1"] != 1.0


def test_cells_take_the_ratio_episode_by_episode():
    def row(noise, ise, seed=0, status="ok"):
        return {"controller": "a", "family": "aSSM", "privileged": False, "env_id": ENV,
                "seed": seed, "noise": noise, "max_steps": "", "status": status, "ise": ise,
                "error": "" if status == "ok" else "boom"}
    rows = [row("none", 2.0), row("mismatch-0", 2.0), row("mismatch-1", 3.0),
            row("mismatch-2", 5.0), row("mismatch-3", math.nan, status="error")]
    (c,) = mismatch.cells(rows)
    assert c["nominal_ise"] == 2.0 and (c["n_draws"], c["n_ok"]) == (4, 3)
    assert c["ratio"] == pytest.approx((1.5, 1.25, 2.0)) and c["ise"][0] == 3.0
    assert "boom" in c["errors"]
    assert mismatch.family_growth([c]) == {"double_pendulum": {"aSSM": (1.5, 1.5, 1.5)}}


def test_merged_reference_rows_are_marked_in_the_mismatch_table_and_csv():
    def row(name, noise, ise, source):
        return {"controller": name, "family": "aSSM", "privileged": False, "env_id": ENV,
                "seed": 0, "noise": noise, "max_steps": "", "status": "ok", "ise": ise,
                "error": "", "source": source}
    rows = [row(n, noise, ise, src) for n, src in (("ref", "reference"), ("mine", "this run"))
            for noise, ise in (("none", 1.0), ("mismatch-0", 2.0))]
    files, md = mismatch.outputs(rows, {ENV: "rad"}, {"ref": "#000000", "mine": "#ff0000"})
    assert "| # | controller | row | nominal ISE" in md
    assert "| `ref` | reference |" in md and "| `mine` | this run |" in md
    table = list(csv.DictReader(files["mismatch.csv"].decode().splitlines()))
    assert {r["controller"]: r["source"] for r in table} == {"ref": "reference", "mine": "this run"}
    _, plain = mismatch.outputs([{k: v for k, v in r.items() if k != "source"} for r in rows],
                                {ENV: "rad"}, {"ref": "#000000", "mine": "#ff0000"})
    assert "| row |" not in plain


def test_cli_mismatch_writes_its_tables_and_figure(tmp_path):
    argv = ["--mismatch", "--envs", "DoublePendulum-Track-v0", "--controllers", "zero-input",
            "koopman-lqr", "--draws", "2", "--max-steps", "40"] + _io(tmp_path)
    assert cli.main(argv) == 0
    out = tmp_path / "out"
    md = (out / "leaderboard.md").read_text()
    section = md.split("## Mismatch")[1]
    assert "### DoublePendulum-Track-v0 (m1 +-10%, m2 +-10%, damping +-30%; 2 draws)" in section
    assert "| `zero-input` |" in section and "Growth of the ISE under mismatch" in section
    # the main tables hold the nominal episodes only
    assert md.split("## Mismatch")[0].count("Feedback noise: ") == 1   # one table: "none"
    rows = list(csv.DictReader((out / "episodes.csv").open()))
    assert sorted(r["noise"] for r in rows) == ["mismatch-0", "mismatch-0", "mismatch-1",
                                                "mismatch-1", "none", "none"]
    mm = {r["controller"]: r for r in csv.DictReader((out / "mismatch.csv").open())}
    nominal = {r["controller"]: float(r["ise"]) for r in rows if r["noise"] == "none"}
    drawn = sorted(float(r["ise"]) for r in rows
                   if r["controller"] == "koopman-lqr" and r["noise"] != "none")
    assert float(mm["koopman-lqr"]["ratio_median"]) == pytest.approx(
        sum(drawn) / 2 / nominal["koopman-lqr"])
    assert float(mm["koopman-lqr"]["ratio_median"]) != pytest.approx(1.0, abs=1e-6)
    assert (out / "figures" / "DoublePendulum-Track-v0-mismatch.png").read_bytes()[:4] == b"\x89PNG"
    assert all(r["physical_m1"] for r in rows if r["noise"] != "none")

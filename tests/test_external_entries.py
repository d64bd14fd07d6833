"""Entries from outside the package (issue 27): the documented example through
``assm-leaderboard --quick --entry``, scored against the committed reference without
rerunning it; the cache keyed on the entry's source; bad entries failing alone; an SB3
agent, a learned model file and an installed entry point; the Python API; the two tube
fractions in the tables."""
import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from controllers import run_episode
from leaderboard import cli, external, manifest, reference
from leaderboard.entries import ENTRIES

ROOT = Path(__file__).resolve().parent.parent
PENDULUM = "assm_gym/DoublePendulum-Track-v0"
SHORT = ["--envs", "DoublePendulum-Track-v0", "--max-steps", "40", "--noise", "none"]


def _io(tmp_path, out="out"):
    return ["--out", str(tmp_path / out), "--cache", str(tmp_path / "cache")]


def _rows(path):
    return list(csv.DictReader(Path(path).open()))


def _git_status():
    try:
        return subprocess.run(["git", "status", "--porcelain", "--untracked-files=all"],
                              cwd=ROOT, capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return None


def _table(md: str, env: str, noise: str = "none") -> list[list[str]]:
    """The rows (cells as strings) of one track table of leaderboard.md."""
    part = md.split(f"## {env}\n")[1].split("\n## ")[0]
    part = part.split("Feedback noise: " + ("none" if noise == "none" else "bounded"))[1]
    lines = [ln for ln in part.split("\n\n")[1].splitlines() if ln.startswith("|")]
    head = [c.strip() for c in lines[0].strip("|").split("|")]
    return [dict(zip(head, (c.strip() for c in ln.strip("|").split("|")))) for ln in lines[2:]]


def test_the_documented_example_runs_only_its_own_episodes_beside_the_reference(
        tmp_path, counted, monkeypatch, capsys):
    monkeypatch.chdir(ROOT)
    before = _git_status()
    # zero input's episode run and cached by this package first: its path is drawn too
    assert cli.main(["--quick", "--controllers", "zero-input", "--envs",
                     "DoublePendulum-Track-v0"] + _io(tmp_path, "zero")) == 0
    counted.clear()
    argv = ["--quick", "--entry", "examples/my_pd.py:MyPD"] + _io(tmp_path)
    assert cli.main(argv) == 0
    assert [(j.entry.name, j.env_id) for j in counted] == [("my-pd", PENDULUM)]  # its own only
    out = tmp_path / "out"
    md = (out / "leaderboard.md").read_text()
    rows = _table(md, "DoublePendulum-Track-v0")
    by_name = {r["controller"].strip("`"): r for r in rows}
    assert by_name["my-pd"]["row"] == "this run"
    ref = reference.read_episodes(reference.folder_for("quick"))
    ref_names = {r["controller"] for r in ref if r["env_id"] == PENDULUM}
    assert ref_names <= set(by_name) and all(by_name[n]["row"] == "reference" for n in ref_names)
    # ranked by ISE among the reference rows: the ranks are 1..n in ISE order
    ises = [float(r["ISE [rad² s]"]) for r in rows]
    assert ises == sorted(ises) and [int(r["#"]) for r in rows] == list(range(1, len(rows) + 1))
    # its score is the harness's; its relative ISE uses the reference's aSSM episode
    mine = next(r for r in _rows(out / "episodes.csv") if r["controller"] == "my-pd")
    from leaderboard.external import import_entry
    entry = import_entry("examples/my_pd.py:MyPD", cwd=ROOT)
    direct = run_episode(entry.factory(PENDULUM), PENDULUM, seed=0)
    assert float(mine["ise"]) == pytest.approx(direct.metrics["ise"], rel=1e-12)
    assm = next(float(r["ise"]) for r in ref if r["controller"] == "assm-mpc"
                and r["env_id"] == PENDULUM)
    assert float(mine["relative_ise"]) == pytest.approx(float(mine["ise"]) / assm, rel=1e-12)
    assert "Rows marked `this run` (`my-pd`)" in md
    assert f"entries and 1 of the {len(ref_names)} reference rows" in md
    assert sorted(p.name for p in (out / "figures").iterdir()) == [
        "DoublePendulum-Track-v0-pareto.png", "DoublePendulum-Track-v0-paths.png",
        "DoublePendulum-Track-v0-relative-ise.png"]
    man = json.loads((out / "manifest.json").read_text())
    assert man["entries"][0]["origin"] == "examples/my_pd.py:MyPD"
    assert man["cells"] == [{"env_id": PENDULUM, "seed": 0, "noise": "none", "max_steps": None}]
    assert "zero-input" in man["reference"]["merged"] and man["versions"]["assm-gym"]
    # the reproduction check compares this run's rows only (the merged ones would agree)
    assert "shares no episode with the reference" in (out / "reproduction.txt").read_text()
    if before is None:          # not a git checkout: said, not passed in silence
        pytest.skip("ran; its 'leaves git status clean' check needs a git checkout")
    assert _git_status() == before


# a pendulum P controller's module: class {cls}, entry name {name}, gain {gain}
P_MODULE = '''
import numpy as np
from controllers import Controller

class {cls}(Controller):
    name = "{name}"
    robots = ("double_pendulum",)
    def act(self, obs, info):
        tip, target, _ = self.spec.split(obs)
        return np.clip({gain} * (target - tip), self.spec.u_low, self.spec.u_high)
'''


def test_a_changed_gain_reruns_and_an_unchanged_entry_is_served(tmp_path, counted, monkeypatch):
    monkeypatch.chdir(tmp_path)
    src = tmp_path / "my_p.py"
    argv = ["--entry", "my_p.py:P"] + SHORT + _io(tmp_path)

    def ise():
        return float(_rows(tmp_path / "out" / "episodes.csv")[0]["ise"])

    src.write_text(P_MODULE.format(cls="P", name="my-p", gain=5.0))
    assert cli.main(argv) == 0 and len(counted) == 1
    first = ise()
    counted.clear()
    assert cli.main(argv) == 0 and counted == [] and ise() == first    # served from the cache
    src.write_text(P_MODULE.format(cls="P", name="my-p", gain=9.0))   # same size, same second: still seen
    assert cli.main(argv) == 0 and len(counted) == 1                     # the key saw the gain
    second = ise()
    assert second != first
    direct = run_episode(external.import_entry("my_p.py:P").factory(PENDULUM), PENDULUM,
                         seed=0, env_kwargs={"max_episode_steps": 40})
    assert second == pytest.approx(direct.metrics["ise"], rel=1e-12)
    # --rerun-reference runs the built-in entries named too
    counted.clear()
    assert cli.main(argv + ["--controllers", "zero-input", "--rerun-reference"]) == 0
    assert [j.entry.name for j in counted] == ["zero-input"]


def test_a_module_entry_on_the_current_folder_reruns_after_an_edit(tmp_path, counted, monkeypatch):
    monkeypatch.chdir(tmp_path)                  # pkg.module:attr, importable from the current folder
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p not in ("", ".")])
    src = tmp_path / "my_mod_p.py"
    argv = ["--entry", "my_mod_p:P"] + SHORT + _io(tmp_path)

    def fresh_process_run():          # a console script's sys.path: no current folder on it
        while str(tmp_path) in sys.path:
            sys.path.remove(str(tmp_path))
        sys.modules.pop("my_mod_p", None)
        return cli.main(argv)

    src.write_text(P_MODULE.format(cls="P", name="my-mod-p", gain=5.0))
    assert fresh_process_run() == 0 and len(counted) == 1
    first = float(_rows(tmp_path / "out" / "episodes.csv")[0]["ise"])
    src.write_text(P_MODULE.format(cls="P", name="my-mod-p", gain=12.5))
    counted.clear()
    assert fresh_process_run() == 0 and len(counted) == 1
    assert float(_rows(tmp_path / "out" / "episodes.csv")[0]["ise"]) != first


def test_an_edit_that_keeps_the_size_and_the_second_runs_the_new_source(tmp_path, counted,
                                                                        monkeypatch):
    """Python takes a timestamp-checked ``__pycache__`` file as current while the source's
    mtime (whole seconds) and size are unchanged: a one-digit edit within the second of the
    last import. The cache key sees the new bytes, so the run must too."""
    import os
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p not in ("", ".")])
    src = tmp_path / "my_mod_q.py"
    argv = ["--entry", "my_mod_q:Q"] + SHORT + _io(tmp_path)

    def fresh_process_run():
        while str(tmp_path) in sys.path:
            sys.path.remove(str(tmp_path))
        sys.modules.pop("my_mod_q", None)
        return cli.main(argv)

    src.write_text(P_MODULE.format(cls="Q", name="my-mod-q", gain=5.0))
    stat = src.stat()
    import py_compile                        # what an earlier plain import leaves behind
    py_compile.compile(str(src), invalidation_mode=py_compile.PycInvalidationMode.TIMESTAMP)
    assert fresh_process_run() == 0 and len(counted) == 1
    first = float(_rows(tmp_path / "out" / "episodes.csv")[0]["ise"])
    src.write_text(P_MODULE.format(cls="Q", name="my-mod-q", gain=7.0))
    os.utime(src, ns=(stat.st_atime_ns, stat.st_mtime_ns))      # the same second, the same size
    assert src.stat().st_size == stat.st_size
    counted.clear()
    assert fresh_process_run() == 0 and len(counted) == 1
    second = float(_rows(tmp_path / "out" / "episodes.csv")[0]["ise"])
    src.write_text(P_MODULE.format(cls="Q", name="my-mod-q", gain=7.0))
    counted.clear()
    assert fresh_process_run() == 0 and counted == []            # unchanged: served
    assert second != first                                     # the new gain ran


def test_the_python_api_hashes_the_module_a_class_comes_from(tmp_path, counted):
    import importlib.util

    from leaderboard import evaluate
    src = tmp_path / "api_script.py"
    body = P_MODULE.format(cls="NB", name="api-nb", gain="KP").replace(
        "class NB", "KP = {kp}\n\nclass NB")

    def run(kp):
        src.write_text(body.format(kp=kp))
        spec = importlib.util.spec_from_file_location("api_script", src)
        mod = importlib.util.module_from_spec(spec)
        sys.modules["api_script"] = mod             # as a script's __main__ is
        spec.loader.exec_module(mod)
        counted.clear()
        board = evaluate(mod.NB, envs=["DoublePendulum-Track-v0"], max_steps=40, noise=["none"],
                         out=tmp_path / "out", cache=tmp_path / "cache")
        return len(counted), board.episodes[0]["ise"]

    n, first = run(80.0)
    assert n == 1 and run(80.0) == (0, first)       # unchanged: served
    n, second = run(20.0)                            # a module-level constant the class reads
    assert n == 1 and second != first


BAD_FILE = '''
import time
import numpy as np
from controllers import Controller

class Good(Controller):
    name = "good"
    robots = ("double_pendulum",)
    def act(self, obs, info):
        return np.zeros(self.spec.n_u)

class Raises(Good):
    def act(self, obs, info):
        raise RuntimeError("my solver exploded")

class Shape(Good):
    def act(self, obs, info):
        return np.zeros(self.spec.n_u + 1)

class NaN(Good):
    def act(self, obs, info):
        return np.full(self.spec.n_u, np.nan)

class Slow(Good):
    def act(self, obs, info):
        time.sleep(0.05)
        return np.zeros(self.spec.n_u)

def not_a_controller(env_id):
    return "hello"
not_a_controller.robots = ("double_pendulum",)
'''


def test_bad_entries_fail_alone_with_their_message(tmp_path, counted, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "bad.py").write_text(BAD_FILE)
    specs = ["good=bad.py:Good", "raises=bad.py:Raises", "shape=bad.py:Shape", "nan=bad.py:NaN",
             "slow=bad.py:Slow", "notctrl=bad.py:not_a_controller",
             "noimport=no_such_module_here:make@pendulum", "noattr=bad.py:Missing@pendulum"]
    argv = sum((["--entry", s] for s in specs), []) + SHORT + ["--step-time-limit", "0.02"] \
        + _io(tmp_path)
    assert cli.main(argv) == 1                      # some episodes failed; the board is written
    rows = {r["controller"]: r for r in _rows(tmp_path / "out" / "episodes.csv")}
    assert set(rows) == {s.split("=")[0] for s in specs}
    assert rows["good"]["status"] == "ok" and float(rows["good"]["ise"]) > 0
    expected = {"raises": "RuntimeError: my solver exploded", "shape": "action must be 2 finite",
                "nan": "action must be 2 finite", "slow": "step time limit 0.02 s",
                "notctrl": "returned a str, not a controllers.Controller",
                "noimport": "No module named 'no_such_module_here'",
                "noattr": "has no 'Missing'; it defines"}
    for name, message in expected.items():
        assert rows[name]["status"] == "failed" and message in rows[name]["error"], rows[name]
    md = (tmp_path / "out" / "leaderboard.md").read_text()
    assert "`raises` failed: RuntimeError: my solver exploded" in md
    err = capsys.readouterr().err
    # said once up front (the import, in the main process) and once per message at the end
    assert "note: entry `noimport` cannot be built here (ModuleNotFoundError" in err
    assert err.count("No module named 'no_such_module_here'") == 2
    assert "7 episode(s) of this run failed" in err
    counted.clear()
    assert cli.main(argv) == 1 and counted == []     # served from the cache, and said so
    assert "7 of the stored episodes failed or diverged" in capsys.readouterr().err


HELPER = "GAIN = {gain}\n"
USES_HELPER = '''
import numpy as np
from controllers import Controller
from gains import GAIN                  # a module beside this file

class P(Controller):
    name = "helped"
    robots = ("double_pendulum",)
    def act(self, obs, info):
        tip, target, _ = self.spec.split(obs)
        gain = GAIN * float(np.load("gain.npy")) if __import__("os").path.exists("gain.npy") else GAIN
        return np.clip(gain * (target - tip), self.spec.u_low, self.spec.u_high)
'''


def test_a_file_entry_imports_and_hashes_the_modules_beside_it(tmp_path, counted, monkeypatch,
                                                               capsys):
    import numpy as np
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "entry.py").write_text(USES_HELPER)
    (mine / "gains.py").write_text(HELPER.format(gain=5.0))
    monkeypatch.chdir(tmp_path)                      # not the entry's folder: as python mine/entry.py
    argv = ["--entry", "mine/entry.py:P"] + SHORT + _io(tmp_path)

    def ise():
        return float(_rows(tmp_path / "out" / "episodes.csv")[0]["ise"])

    assert cli.main(argv) == 0 and len(counted) == 1
    first = ise()
    (mine / "gains.py").write_text(HELPER.format(gain=9.0))   # only the helper changes
    counted.clear()
    assert cli.main(argv) == 0 and len(counted) == 1 and ise() != first
    second = ise()
    # a data file the controller reads is not in the key: served, until --rerun-own
    np.save(tmp_path / "gain.npy", 2.0)
    counted.clear()
    assert cli.main(argv) == 0 and counted == [] and ise() == second
    assert cli.main(argv + ["--rerun-own"]) == 0 and len(counted) == 1 and ise() != second


def test_where_naming_a_robot_the_controller_does_not_run_on_is_refused(tmp_path, counted,
                                                                        monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "bad.py").write_text(BAD_FILE)
    with pytest.raises(SystemExit) as exit_:
        cli.main(["--entry", "bad.py:Good@trunk"] + SHORT + _io(tmp_path))
    assert exit_.value.code == 2 and counted == []
    assert "names the trunk, but it runs on the double_pendulum only" in capsys.readouterr().err


@pytest.mark.parametrize("spec, message", [
    ("zero-input=bad.py:Good", "entry name 'zero-input' is a built-in entry's"),
    ("bad.py", "give MODULE:ATTR or FILE.py:ATTR"),
    ("bad.py:Good@marsrover", "'marsrover' is neither a robot"),
])
def test_entry_specs_are_checked_before_any_episode(tmp_path, counted, monkeypatch, capsys,
                                                    spec, message):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "bad.py").write_text(BAD_FILE)
    with pytest.raises(SystemExit) as exit_:
        cli.main(["--entry", spec] + SHORT + _io(tmp_path))
    assert exit_.value.code == 2 and message in capsys.readouterr().err and counted == []
    with pytest.raises(SystemExit):
        cli.main(["--entry", "a=bad.py:Good", "--entry", "a=bad.py:Slow"] + SHORT + _io(tmp_path))
    assert "two entries named 'a'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(["--quick", "--update-reference", "--entry", "bad.py:Good"] + _io(tmp_path))
    assert "not with entries of your own" in capsys.readouterr().err


def test_a_ppo_agent_trained_with_plain_sb3_gets_a_row(tmp_path, counted):
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    env = make_vec_env(PENDULUM, n_envs=1, seed=0)
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(256)
    model.save(tmp_path / "ppo_pendulum.zip")
    entry = external.agent_entry(str(tmp_path / "ppo_pendulum.zip"))
    assert entry.name == "ppo-pendulum-ppo" and entry.kind == "agent"
    assert {e.split("/")[-1] for e in entry.envs} == {"DoublePendulum-Track-v0"}  # its spaces fit
    assert external.zip_algorithm(tmp_path / "ppo_pendulum.zip") == "PPO"
    shipped = ROOT / "baselines" / "agents" / "double_pendulum.zip"   # with its card
    argv = ["--agent", f"mine={tmp_path / 'ppo_pendulum.zip'}", "--agent",
            f"shipped-sac={shipped}"] + SHORT + _io(tmp_path)
    assert cli.main(argv) == 0
    rows = {r["controller"]: r for r in _rows(tmp_path / "out" / "episodes.csv")}
    assert rows["mine"]["status"] == "ok" and rows["mine"]["training_budget"] == "user-trained"
    assert rows["shipped-sac"]["status"] == "ok"
    # the card agent scores what the built-in sac-rl entry scores on the same episode
    sac = run_episode(ENTRIES["sac-rl"].factory(PENDULUM), PENDULUM, seed=0,
                      env_kwargs={"max_episode_steps": 40})
    assert float(rows["shipped-sac"]["ise"]) == pytest.approx(sac.metrics["ise"], rel=1e-9)


def test_a_learned_model_file_gets_an_mpc_row(tmp_path, counted):
    from controllers.mpc import closed_loop
    from controllers.ssm.pretrained import pretrained_path
    row = closed_loop("double_pendulum", "free")
    mine = tmp_path / "my_model.npz"                 # a model file of the user's (a copy)
    shutil.copy(pretrained_path(row.recipe, "adiabatic", row.interpolation), mine)
    koop = tmp_path / "my_koopman.npz"
    shutil.copy(ROOT / "baselines" / "models" / "double_pendulum_koopman.npz", koop)
    argv = ["--model", str(mine), "--model", str(koop)] + SHORT + _io(tmp_path)
    assert cli.main(argv) == 0
    rows = {r["controller"]: r for r in _rows(tmp_path / "out" / "episodes.csv")}
    assert set(rows) == {"assm-mpc-my-model", "koopman-mpc-my-koopman"}
    kw = {"env_kwargs": {"max_episode_steps": 40}, "seed": 0}
    for name, builtin in (("assm-mpc-my-model", "assm-mpc"), ("koopman-mpc-my-koopman",
                                                              "koopman-mpc")):
        ref = run_episode(ENTRIES[builtin].factory(PENDULUM), PENDULUM, **kw)
        assert rows[name]["status"] == "ok"
        assert float(rows[name]["ise"]) == pytest.approx(ref.metrics["ise"], rel=1e-9), name
    man = json.loads((tmp_path / "out" / "manifest.json").read_text())
    files = {e["name"]: e["files"] for e in man["entries"]}
    assert files["assm-mpc-my-model"][0]["sha256"] == external.file_sha256(mine)
    bad = tmp_path / "not_a_model.npz"
    bad.write_bytes(b"nope")
    with pytest.raises(external.EntryError, match="not an assm-gym model file"):
        external.model_entry(str(bad))


def test_a_model_without_the_static_map_its_rows_need_is_refused_up_front():
    """The trunk's tuned aSSM row with obstacles centers the input cost on the learned static
    inputs (input_cost='target'); a QPR file gridded on reduced coordinates has no static
    map. It is refused before any episode, naming where it can run, and accepted there."""
    from controllers.ssm.pretrained import pretrained_path
    qpr = str(pretrained_path("trunk_5d", "adiabatic", "qpr"))
    with pytest.raises(external.EntryError, match=r"no static map .*on Trunk-PacmanObstacles-v0 "
                       r"penalises.*run this one where it can: .*@Trunk-Figure8-v0,") as err:
        external.model_entry(qpr)
    where = str(err.value).split("@")[-1].split(",")
    assert "Trunk-PacmanObstacles-v0" not in where and "Trunk-Random-v0" in where
    assert external.envs_where("Trunk-Figure8-v0", None) == ("assm_gym/Trunk-Figure8-v0",)
    entry = external.model_entry(qpr + "@Trunk-Figure8-v0")
    assert entry.factory("assm_gym/Trunk-Figure8-v0").model.ssm.grid == "reduced"
    midw = str(pretrained_path("trunk_5d", "adiabatic", "midw"))
    assert external.model_entry(midw).name == "assm-mpc-trunk-5d-adiabatic-midw"


def test_an_installed_packages_entry_is_listed_and_runs_by_name(tmp_path, counted, monkeypatch,
                                                                capsys):
    site = tmp_path / "site"
    (site / "fakepkg").mkdir(parents=True)
    (site / "fakepkg" / "__init__.py").write_text(P_MODULE.format(cls="FakePD", name="fake-pd", gain=20))
    info = site / "fakepkg-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: fakepkg\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[assm_gym.entries]\nfake-pd = fakepkg:FakePD\n")
    (info / "top_level.txt").write_text("fakepkg\n")
    monkeypatch.syspath_prepend(str(site))
    with pytest.raises(SystemExit) as exit_:
        cli.main(["--list"])
    listed = capsys.readouterr().out
    assert exit_.value.code == 0 and "fake-pd" in listed and "double_pendulum" in listed
    assert "assm-mpc" in listed                         # the built-in ones too
    assert cli.main(["--controllers", "fake-pd"] + SHORT + _io(tmp_path)) == 0
    assert [j.entry.name for j in counted] == ["fake-pd"]
    row = _rows(tmp_path / "out" / "episodes.csv")[0]
    assert row["controller"] == "fake-pd" and row["status"] == "ok"
    man = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert man["entries"][0]["kind"] == "entry-point" and "fakepkg==0.1" in man["entries"][0]["origin"]


def test_the_python_api_takes_a_class_defined_in_a_notebook(tmp_path, counted):
    import numpy as np
    from controllers import Controller
    from leaderboard import evaluate

    class NotebookP(Controller):
        name = "notebook-p"
        robots = ("double_pendulum",)

        def act(self, obs, info):
            tip, target, _ = self.spec.split(obs)
            return np.clip(30 * (target - tip), self.spec.u_low, self.spec.u_high)

    board = evaluate(NotebookP, "examples/my_pd.py:MyPD", envs=["DoublePendulum-Track-v0"],
                     max_steps=40, noise=["none"], out=tmp_path / "out", cache=tmp_path / "cache")
    assert {r["controller"] for r in board.episodes} == {"notebook-p", "my-pd"}
    names = [c["controller"] for c in board.table("DoublePendulum-Track-v0")]
    assert board.rank(names[0], "DoublePendulum-Track-v0") == 1 and len(names) == 2
    assert "## DoublePendulum-Track-v0" in board.markdown and board.out == tmp_path / "out"
    cell = board.table("DoublePendulum-Track-v0")[0]
    assert isinstance(cell["ise_median"], float) and isinstance(cell["privileged"], bool)
    assert board.failed == []
    manifest_ = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert "notebook-p came as a Python object (leaderboard.evaluate) and is not" in manifest_["rerun"]
    assert "notebook-p passed as Python objects" in board.markdown


def test_the_time_tube_column_keeps_zero_input_off_the_top_on_the_arms():
    """The quick tables drawn from the committed reference: zero input's path tube is 1
    on both arm tracks (its tip at rest lies on the track), its time tube the lowest."""
    folder = reference.folder_for("quick")
    rows = reference.read_episodes(folder)

    class _Job:   # the reference's own cells
        def __init__(self, r):
            self.env_id, self.seed, self.noise = r["env_id"], int(r["seed"]), r["noise"]
            self.max_steps = None
    records = manifest.reference_records(folder, [_Job(r) for r in rows], ENTRIES.values())
    from leaderboard import reports
    cells = reports.aggregate(reports.add_relative_ise([dict(r["row"]) for r in records]))
    md = reports.to_markdown(cells, {}, {})         # the tables as build_outputs draws them
    for env in ("ShortArm-Trifolium-v0", "LongArm-Spiral-v0"):
        for noise in ("none", "paper"):
            table = {r["controller"].strip("`"): r for r in _table(md, env, noise)}
            zero = float(table.pop("zero-input")["time tube"])
            assert float(next(iter(table.values()))["path tube"]) <= 1.0
            assert zero < min(float(r["time tube"]) for r in table.values()), (env, noise)
    assert md.count("Time tube: share of samples") == md.count("Feedback noise:")
    assert "Path tube: share of samples" in md


def test_the_header_says_whether_this_package_wrote_the_reference(tmp_path, monkeypatch):
    (tmp_path / "leaderboard.md").write_text("code version `0.0.9+abc`.\n")
    text = manifest.merged_note(tmp_path, ["mine"])
    assert "differs from the one that wrote the reference" in text and "0.0.9" in text
    monkeypatch.setattr(manifest, "code_version", lambda: "0.0.9+abc")
    text = manifest.merged_note(tmp_path, ["mine"])
    assert "code is the reference's" in text and "records no model hashes" in text
    (tmp_path / "manifest.json").write_text(json.dumps({"models_hash": "other"}))
    assert "shipped model files hash" in manifest.merged_note(tmp_path, ["mine"])


def test_the_walkthrough_shows_the_example_file_as_it_is():
    doc = (ROOT / "docs" / "leaderboard.md").read_text()
    block = doc.split("<!-- example: examples/my_pd.py -->")[1].split("<!-- /example -->")[0]
    code = block.split("```python\n")[1].split("```")[0]
    assert code == (ROOT / "examples" / "my_pd.py").read_text()
    assert len(code.splitlines()) < 30
    readme = (ROOT / "README.md").read_text()
    assert "docs/leaderboard.md" in readme and "- **Cache and resume**" not in readme


def test_a_run_with_your_entries_writes_beside_the_modes_board(tmp_path, counted, monkeypatch):
    """Without --out, entries of your own go to leaderboard/output/MODE-yours/, so that the
    board `make leaderboard` wrote (MODE/) stays as it was."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "bad.py").write_text(BAD_FILE)
    monkeypatch.setattr(cli, "OUTPUT", tmp_path / "output")
    board = tmp_path / "output" / "custom"
    board.mkdir(parents=True)
    (board / "leaderboard.md").write_text("the mode's board")
    assert cli.main(["--entry", "bad.py:Good"] + SHORT + ["--cache", str(tmp_path / "cache")]) == 0
    assert (tmp_path / "output" / "custom-yours" / "leaderboard.md").is_file()
    assert (board / "leaderboard.md").read_text() == "the mode's board"

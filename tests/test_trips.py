"""The newcomer's trips of issue 27: arguments checked before any work with the valid
choices listed, robot names with hyphens, defaults in --help, no command writing into
the package's shipped files by default, ids without the ``assm_gym/`` prefix."""
import json
import time

import pytest

from baselines.rl import cli as rl_cli
from baselines.rl.agents import AGENTS_DIR
from baselines.rl.envs import robot_name
from controllers import ZeroInput, run_episode
from controllers.ssm import learning, probing


@pytest.mark.parametrize("argv, message", [
    (["--variants", "adiabatc"], "'adiabatc' not valid; valid: adiabatic, first, zeroth"),
    (["--interp", "qpx"], "'qpx' not valid; valid: qpr, midw, rbf"),
    (["--preset", "trunc"], "--preset 'trunc': unknown; valid: double_pendulum, trunk"),
])
def test_assm_learn_checks_its_lists_before_reading_or_fitting(argv, message, capsys):
    start = time.perf_counter()
    with pytest.raises(SystemExit) as exit_:
        learning.main(["no-such-file.npz"] + argv)     # the data file is not even read
    assert exit_.value.code == 2 and message in capsys.readouterr().err
    assert time.perf_counter() - start < 1.0


def test_help_texts_show_defaults_and_robots(capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "250")              # no line breaks inside the phrases
    for main, words in ((learning.main, ["(default: adiabatic,first,zeroth)", "(default: qpr,midw)",
                                         "long_arm: dim=4, n-w=2, n-r=1, copies=5, stride=5",
                                         "tangent=svd"]),
                        (probing.main, ["double_pendulum, trunk, short_arm, long_arm",
                                        "trunk: static=levels, n-static=25",
                                        "long_arm: static=workspace", "default 2)"])):
        with pytest.raises(SystemExit):
            main(["--help"])
        text = capsys.readouterr().out
        for w in words:
            assert w in text, w
    from baselines import tpwl
    with pytest.raises(SystemExit):
        tpwl.main(["--help"])
    text = capsys.readouterr().out
    assert "10% roll-out" in text and "%%" not in text and "(default: 5)" in text
    assert ") (default" not in " ".join(text.split())     # one aside per option, its default


@pytest.mark.parametrize("value", ["0", "-2", "two"])
def test_every_worker_count_is_checked_by_one_rule(value, capsys):
    """assm-probe -j, the shipped models' -j and assm-leaderboard --n-jobs: one type
    (controllers.cli.workers), one message, before any work."""
    from controllers.ssm.pretrained import __main__ as pretrained
    from leaderboard import cli as board
    for main, argv in ((probing.main, ["trunk", "-j", value]),
                       (pretrained.main, ["trunk", "-j", value]),
                       (board.main, ["--n-jobs", value])):
        with pytest.raises(SystemExit) as exit_:
            main(argv)
        assert exit_.value.code == 2
        assert f"a count >= 1, or -1 for every core; got '{value}'" in capsys.readouterr().err


@pytest.mark.parametrize("name, robot", [("short-arm", "short_arm"), ("short_arm", "short_arm"),
                                         ("long-arm", "long_arm"), ("pendulum", "double_pendulum"),
                                         ("ShortArm-Trifolium-v0", "short_arm")])
def test_robot_names_take_hyphens(name, robot):
    assert robot_name(name) == robot
    if not name.endswith("-v0"):                      # assm-probe takes robot names
        assert probing._robot_name(name) == robot


def test_assm_train_says_which_robots_instead_of_a_traceback(capsys):
    with pytest.raises(SystemExit) as exit_:
        rl_cli.main(["marsrover"])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and "robots: double_pendulum, long_arm, short_arm, trunk" in err


def test_ship_copies_outside_the_package_by_default(tmp_path, monkeypatch):
    run = tmp_path / "run"
    run.mkdir()
    (run / "best.zip").write_bytes(b"zip")
    (run / "best.json").write_text(json.dumps({"robot": "double_pendulum"}))
    evals = [{"steps": 1000 * i, "ise": 1.0 / i} for i in range(1, 6)]
    (run / "final.json").write_text(json.dumps({"evaluations": evals, "steps": 5000,
                                                "wall_s": 1.0}))
    monkeypatch.chdir(tmp_path)
    before = sorted(p.name for p in AGENTS_DIR.iterdir())
    dst = rl_cli.ship(run, "pendulum")
    assert dst == rl_cli.SHIPPED / "double_pendulum.zip" and (tmp_path / dst).read_bytes() == b"zip"
    assert json.loads((tmp_path / dst).with_suffix(".json").read_text())["shipped"] == "best"
    assert sorted(p.name for p in AGENTS_DIR.iterdir()) == before
    with pytest.raises(SystemExit):
        rl_cli.main(["pendulum", "--ship-into-package"])      # goes with --ship


def test_run_episode_takes_an_id_without_the_prefix():
    r = run_episode(ZeroInput(), "DoublePendulum-Track-v0", seed=0,
                    env_kwargs={"max_episode_steps": 5})
    assert len(r.inputs) == 5 and r.env_id == "assm_gym/DoublePendulum-Track-v0"


@pytest.mark.parametrize("env_id, panels, obstacle", [("DoublePendulum-Track-v0", 2, False),
                                                      ("Trunk-PacmanObstacles-v0", 3, True)])
def test_rendered_frames_have_a_legend_and_no_empty_panel(env_id, panels, obstacle):
    import gymnasium as gym
    import numpy as np
    env = gym.make(f"assm_gym/{env_id}", render_mode="rgb_array")
    env.reset(seed=0)
    env.step(np.zeros(env.action_space.shape))
    frame = env.render()
    fig = env.unwrapped._renderer.fig
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels[:4] == ["target track", "tube", "tip path", "target now"]
    assert ("obstacle" in labels) == obstacle and labels[-1] == "body"
    assert len(fig.axes) == panels and frame.shape[1] == panels * 256   # 3.2 in at 80 dpi each
    for ax in fig.axes:        # every panel draws something (no empty one)
        assert ax.lines or ax.collections
    env.close()


def test_pendulum_only_grids_prepare_no_kernels(capsys):
    """The pendulum's physics is NumPy: a grid of it alone says nothing about kernels."""
    from leaderboard.entries import ENTRIES
    from leaderboard.grid import Job
    from leaderboard.kernels import compile_kernels
    job = Job(ENTRIES["zero-input"], "assm_gym/DoublePendulum-Track-v0", 0, "none", 0.0)
    assert compile_kernels([job]) == 0.0 and "kernels" not in capsys.readouterr().err


def test_an_installed_package_writes_its_runs_in_the_working_folder(tmp_path, monkeypatch):
    """In a source checkout runs go to the git-ignored leaderboard/output/; where the
    package was pip-installed (no pyproject.toml beside it) to ./leaderboard-output/, so
    nothing is written into site-packages."""
    from leaderboard import cli
    checkout = tmp_path / "repo" / "leaderboard"
    checkout.mkdir(parents=True)
    (checkout.parent / "pyproject.toml").write_text("")
    installed = tmp_path / "site-packages" / "leaderboard"
    installed.mkdir(parents=True)
    monkeypatch.chdir(tmp_path)
    assert cli.output_root(checkout) == checkout / "output"
    assert cli.output_root(installed) == tmp_path / "leaderboard-output"
    assert cli.OUTPUT == cli.output_root() and cli.CACHE == cli.OUTPUT / "cache"

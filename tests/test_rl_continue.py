"""``assm-train``: its help and refusals, its times, and continuing a shipped agent."""
from __future__ import annotations

import json
import re
import time

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from baselines.rl import PRESETS, Trainer, evaluate, load_agent, make_rl_controller  # noqa: E402
from baselines.rl.agents import agent_path  # noqa: E402
from baselines.rl.cli import build_parser, main  # noqa: E402
from baselines.rl.train import RunRefused  # noqa: E402

SHORT = {"task_kwargs": {"period": 2.0}}     # 2-s random tracks (200 steps)
SEEDS = (10 ** 6,)
AGENT = agent_path("double_pendulum")
needs_agent = pytest.mark.skipif(not AGENT.exists(), reason="no shipped pendulum agent")


def _adam_steps(model) -> int:
    """The step count of the actor's Adam optimiser (one per gradient update)."""
    state = model.actor.optimizer.state_dict()["state"]
    return int(next(iter(state.values()))["step"])


def _params(model) -> np.ndarray:
    return np.concatenate([p.detach().numpy().ravel() for p in model.actor.parameters()])


def test_every_option_says_its_real_default():
    parser = build_parser()
    text = parser.format_help()
    assert "see ``--help``" not in text and "(default: None)" not in text
    for action in parser._actions:
        if action.dest != "help":
            assert action.help and len(action.help) > 15, action.dest
    flat = " ".join(text.split())
    for key in ("steps", "eval_every"):      # the per-robot defaults, not "default per robot"
        for robot, preset in PRESETS.items():
            assert f"{robot} {preset[key]:,}" in flat, (key, robot)


def test_too_few_steps_are_refused_before_any_work(tmp_path, capsys):
    run_dir = tmp_path / "run"
    with pytest.raises(SystemExit) as exc:
        main(["pendulum", "--steps", "300", "--run-dir", str(run_dir)])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "learning_starts = 2000" in err and "above 2000" in err
    assert not run_dir.exists()                      # refused before building anything
    trainer = Trainer("pendulum", run_dir, hyper={"learning_starts": 500})
    with pytest.raises(RunRefused, match="after step 500"):
        trainer.run(500)
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        trainer.run(5_000, resume=True)
    with pytest.raises(SystemExit):
        main(["pendulum", "--from-shipped", "--run-dir", str(run_dir)])   # no --steps


#: an earlier row of a card's curve, as if measured on the tests' tracks
EARLIER = {"steps": 5_000, "wall_s": 1.0, "ise": 9.0, "normalised_ise": 0.1, "return": -1.0,
           "zero_input_ise": 123.0, "zero_input_return": -50.0}


@pytest.fixture(scope="module")
def continued(tmp_path_factory):
    """The shipped pendulum agent continued for 100 refill + 200 training steps, then resumed.

    Its card is rewritten to say it was evaluated on the tests' tracks, with an earlier
    row (the zip, and so its SHA-256, is the shipped one): the run keeps that curve."""
    run_dir, copy = tmp_path_factory.mktemp("continued"), tmp_path_factory.mktemp("agent")
    kw = dict(subprocess=False, eval_seeds=SEEDS, env_kwargs=SHORT, refill_steps=100)
    shipped, card = load_agent(AGENT)
    start = card["steps"]
    agent = copy / AGENT.name
    agent.write_bytes(AGENT.read_bytes())
    card_here = {**card, "env_kwargs": SHORT, "evaluation": {**card["evaluation"], "seeds": list(SEEDS)},
                 "evaluations": [EARLIER] + [r for r in card["evaluations"] if r["steps"] >= start]}
    agent.with_suffix(".json").write_text(json.dumps(card_here))
    trainer = Trainer("pendulum", run_dir, **kw)
    t0 = time.perf_counter()
    model = trainer.run(start + 300, from_agent=agent, eval_every=10 ** 6, progress=False)
    wall = time.perf_counter() - t0
    state = {"n_updates": model._n_updates, "adam": _adam_steps(model), "params": _params(model),
             "final": json.loads((run_dir / "final.json").read_text()), "wall": wall,
             "buffer": model.replay_buffer.size() * model.n_envs, "elapsed": trainer.elapsed_s,
             "history": list(trainer.history)}
    return run_dir, shipped, card, state, kw


@needs_agent
def test_continuing_a_shipped_agent_starts_from_it(continued):
    run_dir, shipped, card, s, _ = continued
    start = card["steps"]
    # the first evaluation is the shipped agent's own score on these tracks: same weights
    # and normalisation (a fresh policy, or other statistics, would score otherwise)
    alone = evaluate(make_rl_controller("DoublePendulum-Random-v0"), "DoublePendulum-Random-v0",
                     SEEDS, SHORT)
    assert s["history"][0] == EARLIER                         # the card's curve goes on
    assert s["history"][1]["steps"] == start
    assert s["history"][1]["ise"] == pytest.approx(alone["ise"], rel=1e-9)
    assert {r["zero_input_ise"] for r in s["history"]} == {123.0}   # read, not re-measured
    # the step count and the optimisers go on: 100 refill steps (no update), then one
    # update per 2 env steps
    final = s["final"]
    assert final["steps"] == start + 300 and s["history"][-1]["steps"] == start + 300
    assert s["n_updates"] - shipped._n_updates == 100
    assert s["adam"] == _adam_steps(shipped) + 100 > 100     # not a fresh optimiser
    assert s["buffer"] == 300                                # refilled, then trained on
    assert final["replay_refills"] == [{"at_steps": start, "steps": 100, "actions": (
        "the policy's stochastic actions, no gradient updates")}]
    moved = np.linalg.norm(s["params"] - _params(shipped))
    # trained on, from the shipped weights (0.15 of their norm after 100 updates; a fresh
    # initialisation is further away than that norm)
    assert 0 < moved < 0.5 * np.linalg.norm(_params(shipped))
    assert final["obs_normalisation"]["count"] >= card["obs_normalisation"]["count"] + 300
    assert final["continued_from"]["weights_sha256"] == card["weights_sha256"]
    assert final["wall_s"] > card["wall_s"]                  # training time goes on
    assert 0 < s["elapsed"] <= s["wall"] and s["elapsed"] > 0.8 * s["wall"]   # this run's time


@needs_agent
def test_a_continued_agent_resumes_with_its_replay_buffer(continued):
    run_dir, shipped, card, s, kw = continued
    trainer = Trainer("pendulum", run_dir, **kw)
    with pytest.raises(RunRefused, match="already has"):
        trainer.run(card["steps"] + 300, resume=True)
    model = trainer.run(card["steps"] + 400, resume=True, eval_every=10 ** 6, progress=False)
    assert model._n_updates == s["n_updates"] + 50           # no second refill
    assert len(trainer.refills) == 1 and model.replay_buffer.size() * model.n_envs == 400
    assert trainer.elapsed_s > s["elapsed"] and trainer.history[:len(s["history"])] == s["history"]
    # a resumed run keeps its seed: the checkpoint says it, another one is refused
    assert json.loads((run_dir / "checkpoint" / "state.json").read_text())["seed"] == 0
    with pytest.raises(RunRefused, match="has seed 0, not 1"):
        Trainer("pendulum", run_dir, seed=1, **kw).run(card["steps"] + 500, resume=True)


@needs_agent
def test_assm_train_from_shipped(tmp_path, capsys):
    """The command line a user types: continue the shipped pendulum by a few hundred steps."""
    card = json.loads(AGENT.with_suffix(".json").read_text())
    run_dir = tmp_path / "run"
    args = ["pendulum", "--from-shipped", "--steps", str(card["steps"] + 300), "--refill-steps",
            "100", "--eval-episodes", "1", "--vec-env", "dummy", "--run-dir", str(run_dir)]
    t0 = time.perf_counter()
    main(args)
    wall = time.perf_counter() - t0
    out = dict(re.findall(r"^(\w+)=(\S+)$", capsys.readouterr().out, re.M))
    assert int(out["steps"]) == card["steps"] + 300
    assert 0.8 * wall - 1 <= float(out["wall_s"]) <= wall + 1      # the command's real time
    assert float(out["training_wall_s"]) > card["wall_s"]
    final = json.loads((run_dir / "final.json").read_text())
    assert final["vec_env"] == "dummy" and final["continued_from"]["steps"] == card["steps"]
    with pytest.raises(SystemExit):               # the folder holds a run now: --resume it
        main(args)
    assert "already holds a run" in capsys.readouterr().err


@pytest.mark.parametrize("robot", sorted(p.stem for p in AGENT.parent.glob("*.zip")))
def test_every_shipped_agent_loads_for_training(robot, tmp_path):
    """Every shipped zip + card gives a model ready to train on: weights, optimiser states,
    step count and normalisation statistics (18 s for the four on a loaded 2-core machine)."""
    path = AGENT.parent / f"{robot}.zip"          # a robot's agent, or another of it
    shipped, card = load_agent(path)
    trainer = Trainer(card["robot"], tmp_path, subprocess=False, env_kwargs=card["env_kwargs"] or None)
    model, _ = trainer.load_for_training(path)
    venv = model.get_env()
    try:
        assert model.num_timesteps == card["steps"] and model.replay_buffer.size() == 0
        assert _adam_steps(model) == model._n_updates == shipped._n_updates > 0
        assert venv.obs_rms.count == card["obs_normalisation"]["count"]
        x = venv.reset()
        np.testing.assert_array_equal(model.predict(x, deterministic=True)[0],
                                      shipped.predict(x, deterministic=True)[0])
    finally:
        venv.close()


def test_where_the_envs_run_does_not_change_training(tmp_path):
    """``--vec-env dummy`` and ``subproc`` (the benchmark's choice) train the same agent."""
    hyper = {"learning_starts": 300, "buffer_size": 1_000, "batch_size": 32,
             "policy_kwargs": {"net_arch": [16, 16]}}
    params = []
    for subprocess in (False, True):
        trainer = Trainer("pendulum", tmp_path / str(subprocess), seed=5, hyper=hyper,
                          subprocess=subprocess, eval_seeds=SEEDS, env_kwargs=SHORT)
        model = trainer.run(400, eval_every=10 ** 6, checkpoint_every=10 ** 6, progress=False)
        assert model._n_updates == 50
        params.append(_params(model))
    np.testing.assert_array_equal(params[0], params[1])


def test_plateau_rule_on_a_curve():
    """The card's plateau verdict: the last 20% of steps against the best before them,
    with at least three evaluations in that last share."""
    from baselines.rl.train import plateau
    curve = lambda ises: [{"steps": 10_000 * i, "ise": v} for i, v in enumerate(ises)]
    flat = curve([10, 5, 3, 2.0, 1.9, 1.95, 1.9, 1.9, 1.88, 1.87, 1.86, 1.9, 1.9, 1.9, 1.9,
                  1.9])     # 1.88 by 120k -> 1.86 at 100k: in (120k, 150k] nothing better
    verdict = plateau(flat)
    assert verdict["reached"] and verdict["improvement"] == pytest.approx(0.0, abs=1e-4)
    assert verdict["evaluations_in_last_share"] == 3
    pair = plateau(flat[:11])     # (80k, 100k] holds two points: not enough
    assert not pair["reached"] and plateau(flat[:11], min_evals=2)["reached"]
    assert pair["improvement"] == pytest.approx(1 - 1.86 / 1.88, abs=1e-4)
    falling = plateau(curve([10, 5, 3, 2.0, 1.5, 1.0]))   # 1.5 by 40k -> 1.0: a third
    assert not falling["reached"] and falling["improvement"] == pytest.approx(1 / 3, abs=1e-3)


def test_until_plateau_stops_training_at_the_verdict(tmp_path, monkeypatch):
    """``until_plateau``: training ends after the evaluation whose verdict is a plateau,
    saves its final agent, and says why it stopped; without it the run goes to --steps."""
    import baselines.rl.train as train
    calls = []

    def flat_after_two(history, **kw):
        calls.append(len(history))
        return {"reached": len(history) >= 3}      # the start, 100 and 200 steps

    monkeypatch.setattr(train, "plateau", flat_after_two)
    hyper = {"learning_starts": 50, "batch_size": 16, "buffer_size": 1000,
             "policy_kwargs": {"net_arch": [16, 16]}}
    trainer = Trainer("pendulum", tmp_path / "run", seed=5, hyper=hyper, subprocess=False,
                      eval_seeds=SEEDS, env_kwargs=SHORT)
    model = trainer.run(1_000, eval_every=100, checkpoint_every=10 ** 6, progress=False,
                        until_plateau=True)
    assert trainer.stopped_by == "plateau" and model.num_timesteps == 200
    assert json.loads((tmp_path / "run" / "final.json").read_text())["steps"] == 200
    trainer = Trainer("pendulum", tmp_path / "run2", seed=5, hyper=hyper, subprocess=False,
                      eval_seeds=SEEDS, env_kwargs=SHORT)
    model = trainer.run(300, eval_every=100, checkpoint_every=10 ** 6, progress=False)
    assert trainer.stopped_by == "steps" and model.num_timesteps == 300


def test_seed_spread_over_run_folders(tmp_path):
    """--seed-runs: the card's spread is over distinct seeds on the same held-out tracks."""
    from baselines.rl.cli import seed_spread

    def run(name, seed, ises, eval_seeds=(10 ** 6,), robot="double_pendulum"):
        d = tmp_path / name
        d.mkdir()
        curve = [{"steps": 10_000 * i, "ise": v} for i, v in enumerate(ises)]
        (d / "final.json").write_text(json.dumps({
            "seed": seed, "robot": robot, "steps": curve[-1]["steps"], "evaluations": curve,
            "evaluation": {"seeds": list(eval_seeds)}, "stopped_by": "steps"}))
        return d

    a, b, c = run("a", 0, [9, 3, 2, 1.0]), run("b", 1, [9, 4, 3]), run("c", 2, [9, 5, 2.5, 2])
    spread = seed_spread([a, b, c])
    assert spread["n_seeds"] == 3 and [r["seed"] for r in spread["runs"]] == [0, 1, 2]
    assert (spread["best_ise_min"], spread["best_ise_median"], spread["best_ise_max"]) == (1.0, 2, 3)
    with pytest.raises(ValueError, match="same seed"):
        seed_spread([a, run("d", 0, [5, 4])])
    with pytest.raises(ValueError, match="held-out tracks"):
        seed_spread([a, run("e", 3, [5, 4], eval_seeds=(7,))])

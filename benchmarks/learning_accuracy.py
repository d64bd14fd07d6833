"""Learning accuracy of the aSSM models (issue 5): prints the figures, ends with name=value lines.

Double pendulum (always): from the shipped models in controllers/ssm/pretrained/,

- static SSMs (d = 2, n_w = n_r = 3): NMTE on *fresh* test decays about the same static
  points (a new probing seed, never seen in training), mean over the 37 points;
- the paper's adiabatic test of the double pendulum (docs/methods.md, "Validation"): a
  slow Perlin path of static angles at epsilon = 0.005 plus a Lorenz deviation delta = 0, 1.2, 3.2 on the top torque, predicted
  from rest over 200 s by the aSSM, first- and zeroth-order models (MIDW and QPR);
- the paper's open-loop validation (docs/methods.md, "Validation") on a fresh random
  controlled response (NMTE per start point over 0.05 s, mean wall time per prediction) with PNG maps;
- the fit time of all variants from the data file, when ``data/double_pendulum_s0.npz``
  exists (``python -m controllers.ssm.pretrained double_pendulum`` writes it).

Arms (4D models; the paper's 6D has spurious unstable directions here): held-out test
decay NMTE stored in the shipped model, the open-loop maps over 0.1 s windows and a
30 s random-input prediction (re-anchored every 0.1 s). Trunk (5D and 4D): held-out
test-decay NMTE, the learned origin spectrum against the simulator's linearisation,
open-loop maps on a fresh random response, the fit time. A robot that is not in ROBOTS
or has no shipped model is reported as missing with ``nan``.

    python benchmarks/learning_accuracy.py [--out benchmarks/figures] [--quick] [--only trunk]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from assm_gym.robots import ROBOTS, make_robot  # noqa: E402
from controllers.ssm import LocalSSM, load_dataset, nmte, probe  # noqa: E402
from controllers.cli import workers  # noqa: E402
from controllers.ssm.learning import learn  # noqa: E402
from controllers.ssm.pretrained import load_pretrained  # noqa: E402
from controllers.ssm.validate import (controlled_test_run, long_prediction,  # noqa: E402
                                      open_loop_validation, pendulum_adiabatic_test,
                                      plot_adiabatic_test, plot_nmte_maps)


def node_ssms(model):
    """The static SSMs stored in an adiabatic model file (one LocalSSM per static point)."""
    out = []
    for i, q in enumerate(model.q_nodes_):
        Z = model.Z_nodes_[i]
        c = {k: Z[sl].reshape(shp) for k, (sl, shp) in model._slices.items()}
        out.append(LocalSSM(c["V"], c["W"], c["R"], c["B"], c["u_s"], c["y_s"], model.C_,
                            model.exps_w_, model.exps_r_, model.dt_))
    return out


def pendulum(out: Path, quick: bool, jobs: int) -> dict:
    res = {}
    models = {f"{v}_{i}": load_pretrained("double_pendulum", v, i)
              for v in ("adiabatic", "first") for i in ("qpr", "midw")}
    models["zeroth"] = load_pretrained("double_pendulum", "zeroth")
    m = models["adiabatic_qpr"]
    print(f"== double pendulum: {m!r}\n   data hash {m.data_hash_[:16]}, "
          f"training-split test NMTE (stored) mean {np.nanmean(m.static_nmte_):.3f}%")
    # fresh test decays about the same static points (new seed)
    t0 = time.perf_counter()
    ssms = node_ssms(m)
    t_trunc = m.t_trunc
    fresh = probe("double_pendulum", seed=1000, n_jobs=jobs, progress=False, n_decays=1,
                  n_test=1, t_decay=30.0 if quick else 100.0, t_ctrl=0.05, t_large=0.05)
    errs, errs20 = [], []
    for loc, d in zip(ssms, fresh.decays):
        assert np.allclose(loc.u_s, d.u_s), "static points differ from the model's"
        y = d.trajectories[0][int(round(t_trunc / m.dt_)):]
        for store, n in ((errs, len(y)), (errs20, int(20 / m.dt_) + 1)):
            yt = y[:n]
            pred = loc.simulate(yt[0], np.tile(loc.u_s, (n - 1, 1))).y
            store.append(nmte(pred - loc.y_s, yt - loc.y_s))
    errs, errs20 = np.array(errs), np.array(errs20)
    print(f"   static SSM NMTE on fresh test decays ({len(errs)} points, {t_trunc:g} s truncated): "
          f"mean {errs.mean():.3f}%  median {np.median(errs):.3f}%  max {errs.max():.3f}%  "
          f"[first 20 s only: mean {errs20.mean():.3f}%]  ({time.perf_counter() - t0:.1f} s)")
    lam = ssms[0].R[:, :2]
    lam = np.linalg.eigvals(lam)
    M, C, K = make_robot("double_pendulum").linearisation()
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
    true = np.linalg.eigvals(A)
    slow = true[np.argsort(-true.real)][:2]
    print("   origin spectrum learned: " + ", ".join(f"{z:.4f}" for z in lam)
          + "   true slow pair: " + ", ".join(f"{z:.4f}" for z in slow))
    res["pendulum_nmte"] = errs.mean()
    res["pendulum_nmte_20s"] = errs20.mean()
    # the paper's adiabatic test
    t0 = time.perf_counter()
    ad = pendulum_adiabatic_test(models, make_robot("double_pendulum"),
                                 eps=0.02 if quick else 0.005)
    print(f"   adiabatic test (epsilon {0.02 if quick else 0.005}, Lorenz on tau1), NMTE [%] of the "
          f"angles over the whole run ({time.perf_counter() - t0:.1f} s):")
    names = list(models)
    print("     delta  " + "".join(f"{n:>15s}" for n in names))
    for dl, r in ad.items():
        print(f"     {dl:5.1f}  " + "".join(f"{r['nmte'][n]:15.2f}" for n in names))
        for n in names:
            res[f"pendulum_adiabatic_d{dl:g}_{n}"] = r["nmte"][n]
        res[f"pendulum_assm_beats_zeroth_d{dl:g}"] = int(
            r["nmte"]["adiabatic_qpr"] < r["nmte"]["zeroth"]
            and r["nmte"]["first_qpr"] < r["nmte"]["zeroth"])
    png = plot_adiabatic_test({k: {**v, "z_pred": {n: v["z_pred"][n] for n in
                                                    ("adiabatic_qpr", "first_qpr", "zeroth",
                                                     "adiabatic_midw")}} for k, v in ad.items()},
                              out / "pendulum_adiabatic_test.png",
                              window=(50, 150) if not quick else (10, 40))
    print(f"   wrote {png}")
    # section 4.3 open-loop validation on a fresh random response
    robot = make_robot("double_pendulum")
    delta = np.max(np.abs(np.stack([s.u_s for s in ssms])), axis=0)
    run = controlled_test_run(robot, 20.0 if quick else 60.0, delta, 0.5, seed=2024)
    ol = {n: open_loop_validation(mm, run, 0.05, 0.5, seed=0) for n, mm in models.items()}
    print(f"   open-loop validation (sec. 4.3): random inputs |u_d| <= {np.round(delta, 2)} N m, "
          f"{run.u.shape[0] * run.dt:g} s, {len(ol['zeroth'].nmte)} start points, 0.05 s horizon")
    for n, r in ol.items():
        far = np.linalg.norm(r.z0, axis=1) > 0.5 * np.max(np.linalg.norm(r.z0, axis=1))
        print(f"     {n:15s} NMTE mean {r.mean:6.3f}%  median {np.median(r.nmte):6.3f}%  "
              f"far half {np.mean(r.nmte[far]):6.3f}%   {r.mean_ms:6.3f} ms/prediction")
        res[f"pendulum_openloop_{n}"] = r.mean
        res[f"pendulum_openloop_ms_{n}"] = r.mean_ms
    png = plot_nmte_maps(ol, out / "pendulum_open_loop_maps.png", units="[rad]",
                         title="double pendulum: open-loop NMTE per start point (0.05 s)")
    print(f"   wrote {png}")
    data_file = ROOT / "data" / "double_pendulum_s0.npz"
    if data_file.is_file():
        data = load_dataset(data_file)
        t0 = time.perf_counter()
        learn(data)
        res["pendulum_fit_s"] = time.perf_counter() - t0
        print(f"   fit time of all 5 variants from {data_file.name}: {res['pendulum_fit_s']:.2f} s")
    else:
        res["pendulum_fit_s"] = float("nan")
        print(f"   no {data_file} (run python -m controllers.ssm.pretrained double_pendulum): "
              "fit time not measured")
    return res


def arm(robot: str, prefix: str, key: str, out: Path, quick: bool) -> dict:
    """Shipped arm models: held-out test-decay NMTE (stored in the file), open-loop maps
    (0.1 s windows, the arms' MPC horizon) and a 30 s random-input prediction."""
    res = {}
    models = {f"{v}_{i}": load_pretrained(prefix, v, i)
              for v in ("adiabatic", "first") for i in ("qpr", "midw")}
    models["zeroth"] = load_pretrained(prefix, "zeroth")
    m = models["adiabatic_qpr"]
    res[key] = float(np.nanmean(m.static_nmte_))
    lam = np.linalg.eigvals(m.R0_[:, :m.dim])
    print(f"== {robot}: {m!r}\n   static SSM NMTE on held-out test decays (stored in the model, "
          f"{len(m.static_nmte_)} points): mean {res[key]:.3f}%  max {np.nanmax(m.static_nmte_):.3f}%"
          f"\n   origin spectrum: " + ", ".join(f"{z:.3f}" for z in np.sort_complex(lam))
          + f"\n   fit time (stored): {m.fit_s_:.1f} s")
    rb = make_robot(robot)
    run = controlled_test_run(rb, 10.0 if quick else 30.0, 0.5 * rb.torque_limit, 1.0, seed=2024)
    ol = {n: open_loop_validation(mm, run, 0.1, 0.5, seed=0) for n, mm in models.items()}
    print(f"   open-loop validation: random couples |u_d| <= {0.5 * rb.torque_limit:g} N m (knots "
          f"1 s), {run.u.shape[0] * run.dt:g} s, 0.1 s windows, tips from the rest tip")
    for n, r in ol.items():
        lp = long_prediction(models[n], run, 0.1)
        print(f"     {n:15s} NMTE mean {r.mean:6.3f}%  {r.mean_ms:6.2f} ms/prediction   "
              f"whole-run prediction {lp:7.2f}%")
        res[f"{robot}_openloop_{n}"] = r.mean
        res[f"{robot}_30s_{n}"] = lp
    png = plot_nmte_maps(ol, out / f"{robot}_open_loop_maps.png", units="[m]",
                         title=f"{robot}: open-loop NMTE per start point (0.1 s)")
    print(f"   wrote {png}")
    return res


# trunk open-loop test runs at the paper's two mean tip speeds (~125 and ~265 mm/s):
# name -> (c [mN], knot spacing [s]) of u = c + u_d, |u_d| <= c
TRUNK_SPEEDS = {"slow": (133.0, 0.1), "fast": (350.0, 0.1)}


def trunk(out: Path, quick: bool) -> dict:
    """Shipped trunk models (5D, 4D): held-out test-decay NMTE, learned vs simulator
    spectrum, open-loop maps on a fresh random response, fit time."""
    res = {}
    m5 = {f"{v}_{i}": load_pretrained("trunk_5d", v, i)
          for v in ("adiabatic", "first") for i in ("qpr", "midw")}
    m5["zeroth"] = load_pretrained("trunk_5d", "zeroth")
    m4 = load_pretrained("trunk_4d", "adiabatic", "qpr")
    m = m5["adiabatic_qpr"]
    res["trunk5d_nmte"] = float(np.nanmean(m.static_nmte_))
    res["trunk4d_nmte"] = float(np.nanmean(m4.static_nmte_))
    print(f"== trunk: {m!r}\n   static SSM NMTE on held-out test decays ({len(m.static_nmte_)} "
          f"points): 5D mean {res['trunk5d_nmte']:.3f}% (origin {m.static_nmte_[0]:.3f}%), "
          f"4D mean {res['trunk4d_nmte']:.3f}%")
    rb = make_robot("trunk")
    for name, mm in (("5D", m), ("4D", m4)):
        lam = np.sort_complex(np.linalg.eigvals(mm.R0_[:, :mm.dim]))
        print(f"   learned {name} origin spectrum: " + ", ".join(f"{z:.3f}" for z in lam))
    try:
        # the two bending pairs (about -1.8 +- 11.0i and -1.9 +- 11.1i) and the slowest real
        # modes (about -11/s)
        pair = rb.linear_spectrum(k=4, sigma=11j)
        real = rb.linear_spectrum(k=2, sigma=-8.0)
        print("   simulator spectrum (linearised at rest): near 12i: "
              + ", ".join(f"{z:.3f}" for z in pair) + "; near -8: "
              + ", ".join(f"{z:.3f}" for z in real))
        for name, mm in (("5D", m), ("4D", m4)):
            lam = np.linalg.eigvals(mm.R0_[:, :mm.dim])
            top = lam[lam.imag > 0]
            ref = pair[pair.imag > 0]
            err = [float(np.min(np.abs(ref - z)) / np.abs(ref[np.argmin(np.abs(ref - z))]))
                   for z in top]
            key = f"trunk{name.lower()}_pair_rel_err"
            res[key] = max(err) if err else float("nan")
            print(f"   learned {name} pair(s) vs simulator: relative distance "
                  + ", ".join(f"{e:.3f}" for e in err))
    except Exception as e:  # pragma: no cover
        print(f"   simulator spectrum unavailable ({e})")
    models = dict(m5)
    models["4d_adiabatic_qpr"] = m4
    models["4d_adiabatic_midw"] = load_pretrained("trunk_4d", "adiabatic", "midw")
    models["4d_zeroth"] = load_pretrained("trunk_4d", "zeroth")
    # the paper's two speeds: random cable tensions u = c + u_d, |u_d| <= c (so 0..2c),
    # from the static state at c (slow: 124 mm/s, |x|, |y| <= 25 mm; fast: 263 mm/s, 52 mm)
    for tag, (c, knot) in TRUNK_SPEEDS.items():
        run = controlled_test_run(rb, 3.0 if quick else 10.0, c, knot, seed=2024,
                                  u_center=np.full(rb.n_u, c))
        tip = run.obs[:, m.tip_index_]
        speed = float(np.mean(np.linalg.norm(np.diff(tip, axis=0), axis=1)) / run.dt)
        res[f"trunk_speed_{tag}"] = speed
        ol = {n: open_loop_validation(mm, run, 0.05, 0.5, seed=0) for n, mm in models.items()}
        print(f"   open-loop validation ({tag}): u = {c:g} +- {c:g} mN random (knots {knot:g} s), "
              f"{run.u.shape[0] * run.dt:g} s, mean tip speed {speed:.0f} mm/s, tip within "
              f"|x| <= {np.abs(tip[:, 0]).max():.0f}, |y| <= {np.abs(tip[:, 1]).max():.0f}, "
              f"z in [{tip[:, 2].min():.0f}, {tip[:, 2].max():.0f}] mm, 0.05 s windows")
        r0 = ol["zeroth"]
        dist = np.linalg.norm(r0.z0, axis=1)
        far = dist > np.median(dist)
        for n, r in ol.items():
            res[f"trunk_openloop_{tag}_{n}"] = r.mean
            res[f"trunk_openloop_far_{tag}_{n}"] = float(np.mean(r.nmte[far]))
            print(f"     {n:17s} NMTE mean {r.mean:6.3f}%  far half {np.mean(r.nmte[far]):6.3f}%"
                  f"  {r.mean_ms:6.2f} ms/prediction")
        res[f"trunk5d_beats_zeroth_far_{tag}"] = int(
            res[f"trunk_openloop_far_{tag}_adiabatic_qpr"] < res[f"trunk_openloop_far_{tag}_zeroth"]
            and res[f"trunk_openloop_far_{tag}_adiabatic_midw"] < res[f"trunk_openloop_far_{tag}_zeroth"])
        png = plot_nmte_maps(ol, out / f"trunk_open_loop_maps_{tag}.png", units="[mm]",
                             title=f"trunk ({speed:.0f} mm/s): open-loop NMTE per start point (0.05 s)")
        print(f"   wrote {png}")
    data_file = ROOT / "data" / "trunk_s0.npz"
    if data_file.is_file():
        data = load_dataset(data_file)
        t0 = time.perf_counter()
        learn(data, variants=("adiabatic",), interpolations=("qpr",))
        res["trunk5d_fit_s"] = time.perf_counter() - t0
        print(f"   fit time of the 5D aSSM (QPR) from {data_file.name}: {res['trunk5d_fit_s']:.2f} s")
    else:
        res["trunk5d_fit_s"] = float(m.fit_s_)
        print(f"   fit time stored in the model: {m.fit_s_:.2f} s")
    return res


def soft_robots(out: Path, quick: bool, only=None) -> dict:
    res = {"trunk5d_nmte": float("nan"), "short_arm_nmte": float("nan"),
           "long_arm_nmte": float("nan"), "trunk5d_fit_s": float("nan")}
    for robot, key, prefix in [("trunk", "trunk5d_nmte", "trunk_5d"),
                               ("short_arm", "short_arm_nmte", "short_arm_4d"),
                               ("long_arm", "long_arm_nmte", "long_arm_4d")]:
        if only is not None and robot not in only:
            continue
        if robot not in ROBOTS:
            print(f"== {robot}: not in assm_gym.robots.ROBOTS yet; no model, {key}=nan")
            continue
        try:
            load_pretrained(prefix, "adiabatic", "qpr")
        except (FileNotFoundError, KeyError) as e:
            print(f"== {robot}: in ROBOTS but no shipped model ({e}); {key}=nan")
            continue
        res.update(trunk(out, quick) if robot == "trunk" else arm(robot, prefix, key, out, quick))
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "figures"), help="folder for PNGs")
    ap.add_argument("--quick", action="store_true", help="shorter runs (a smoke test)")
    ap.add_argument("-j", "--jobs", type=workers, default=2)
    ap.add_argument("--skip-pendulum", action="store_true", help="only the soft robots")
    ap.add_argument("--only", default=None, help="comma list of pendulum, trunk, short_arm, "
                    "long_arm (default: all)")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    only = None if a.only is None else {w.strip() for w in a.only.split(",") if w.strip()}
    skip_p = a.skip_pendulum or (only is not None and "pendulum" not in only)
    res = {} if skip_p else pendulum(out, a.quick, a.jobs)
    res.update(soft_robots(out, a.quick, only))
    print()
    for k in ["pendulum_nmte", "pendulum_nmte_20s", "pendulum_fit_s",
              "pendulum_assm_beats_zeroth_d0", "pendulum_assm_beats_zeroth_d1.2",
              "pendulum_assm_beats_zeroth_d3.2", "trunk5d_nmte", "short_arm_nmte",
              "long_arm_nmte", "trunk5d_fit_s"]:
        print(f"{k}={res.get(k, float('nan')):.4g}")
    for k in sorted(res):
        if k.startswith(("pendulum_adiabatic_", "pendulum_openloop", "short_arm_", "long_arm_",
                         "trunk_", "trunk4d", "trunk5d_pair", "trunk5d_beats")) \
                and k not in ("short_arm_nmte", "long_arm_nmte"):
            print(f"{k}={res[k]:.4g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Probing data: decays about static points and controlled runs, as an experimenter records them.

Everything is the robot's *observable* (the tip, or the pendulum's phase space) sampled
at the robot's step ``dt``; ``tip_index`` says which observable entries are the tip.
A :class:`ProbeData` is saved as one file (kind ``assm_dataset``) with its generating
parameters, seed and content hash.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .fileio import SSMFileError, atomic_write_npz, read_npz, to_jsonable

DATASET_KIND = "assm_dataset"
DATASET_VERSION = 1


@dataclass
class DecaySet:
    """Free decays about one static point (input held at ``u_s`` after a push).

    Attributes:
        u_s: the static input (n_u,), robot input units.
        obs_s: the observable at rest under ``u_s`` (n_obs,).
        z_s: the tip at rest under ``u_s`` (n_w,).
        trajectories: (n_decays, T, n_obs) observables from the release on.
        n_test: the last ``n_test`` decays are the test split.
        dt: sampling step [s].
        static_gain: d obs_s / d u (n_obs, n_u) at ``u_s`` [observable units per input
            unit], where the probing measured it (``gain_step``), else None.
    """

    u_s: np.ndarray
    obs_s: np.ndarray
    z_s: np.ndarray
    trajectories: np.ndarray
    n_test: int
    dt: float
    static_gain: np.ndarray | None = None

    @property
    def train(self) -> list[np.ndarray]:
        n = len(self.trajectories) - self.n_test
        return list(self.trajectories[:n])

    @property
    def test(self) -> list[np.ndarray]:
        n = len(self.trajectories) - self.n_test
        return list(self.trajectories[n:])


@dataclass
class ControlledRun:
    """One controlled response u(t) = u_s + u_d(t), from rest at ``u_s``.

    ``obs`` (T + 1, n_obs) at t = 0, dt, ..., T dt; ``u`` (T, n_u) the inputs actually
    applied (after clipping to the box) on each step, held constant over it.
    """

    u_s: np.ndarray
    obs_s: np.ndarray
    z_s: np.ndarray
    obs: np.ndarray
    u: np.ndarray
    dt: float
    delta: float = 0.0


@dataclass
class ProbeData:
    """A probing data set (see module docstring).

    ``decays[i]`` and ``controlled[i]`` belong to static point i; ``origin`` is the index
    of the zero input; ``large`` is the controlled run about the origin with large
    deviations (for the zeroth-order B(0)).
    """

    robot: str
    robot_kwargs: dict
    dt: float
    n_u: int
    n_w: int
    n_obs: int
    tip_index: np.ndarray
    u_low: np.ndarray
    u_high: np.ndarray
    params: dict
    seed: int
    decays: list[DecaySet]
    controlled: list[ControlledRun]
    large: ControlledRun | None
    origin: int
    hash: str = ""
    extra: dict = field(default_factory=dict)

    @property
    def u_s(self) -> np.ndarray:
        return np.stack([d.u_s for d in self.decays])

    @property
    def z_s(self) -> np.ndarray:
        return np.stack([d.z_s for d in self.decays])

    def summary(self) -> str:
        dec = self.decays[0].trajectories
        lines = [f"robot {self.robot} {self.robot_kwargs or ''} dt={self.dt} s, seed {self.seed}",
                 f"{len(self.decays)} static points (origin #{self.origin}), "
                 f"{dec.shape[0]} decays each ({self.decays[0].n_test} test) of "
                 f"{(dec.shape[1] - 1) * self.dt:g} s",
                 f"controlled runs: {len(self.controlled)} of "
                 f"{(self.controlled[0].u.shape[0] * self.dt if self.controlled else 0):g} s"]
        if self.large is not None:
            lines.append(f"large-input run about the origin: {self.large.u.shape[0] * self.dt:g} s,"
                         f" delta {self.large.delta}")
        if all(d.static_gain is not None for d in self.decays):
            lines.append("static gains at every static point")
        lines.append(f"hash {self.hash[:16]}")
        return "\n".join(lines)

    # -- files -----------------------------------------------------------------------
    def save(self, path) -> str:
        """Write the data set atomically to ``path`` (npz); returns and stores its hash."""
        meta = {"kind": DATASET_KIND, "format_version": DATASET_VERSION, "robot": self.robot,
                "robot_kwargs": to_jsonable(self.robot_kwargs), "dt": self.dt,
                "n_u": self.n_u, "n_w": self.n_w, "n_obs": self.n_obs,
                "params": to_jsonable(self.params), "seed": self.seed, "origin": self.origin,
                "n_test": int(self.decays[0].n_test),
                "deltas": [float(c.delta) for c in self.controlled],
                "large_delta": None if self.large is None else float(self.large.delta),
                "info": to_jsonable(self.extra)}
        arrays = {"tip_index": np.asarray(self.tip_index), "u_low": self.u_low,
                  "u_high": self.u_high, "u_s": self.u_s,
                  "obs_s": np.stack([d.obs_s for d in self.decays]), "z_s": self.z_s,
                  "decays": np.stack([d.trajectories for d in self.decays])}
        if self.controlled:
            arrays["ctrl_obs"] = np.stack([c.obs for c in self.controlled])
            arrays["ctrl_u"] = np.stack([c.u for c in self.controlled])
        if self.large is not None:
            arrays["large_obs"], arrays["large_u"] = self.large.obs, self.large.u
        if all(d.static_gain is not None for d in self.decays):
            arrays["static_gain"] = np.stack([d.static_gain for d in self.decays])
        self.hash = atomic_write_npz(path, meta, arrays)
        return self.hash

    @classmethod
    def load(cls, path) -> "ProbeData":
        """Read a data set written by :meth:`save`; raises SSMFileError if it is not one."""
        meta, a = read_npz(path, DATASET_KIND, (DATASET_VERSION,))
        try:
            dt, n_test = float(meta["dt"]), int(meta["n_test"])
            gains = a["static_gain"] if "static_gain" in a else None
            decays = [DecaySet(a["u_s"][i], a["obs_s"][i], a["z_s"][i], a["decays"][i], n_test, dt,
                               None if gains is None else gains[i])
                      for i in range(a["u_s"].shape[0])]
            controlled = []
            if "ctrl_obs" in a:
                controlled = [ControlledRun(a["u_s"][i], a["obs_s"][i], a["z_s"][i],
                                            a["ctrl_obs"][i], a["ctrl_u"][i], dt,
                                            meta["deltas"][i]) for i in range(len(decays))]
            o = int(meta["origin"])
            large = None
            if "large_obs" in a:
                large = ControlledRun(a["u_s"][o], a["obs_s"][o], a["z_s"][o], a["large_obs"],
                                      a["large_u"], dt, meta["large_delta"])
            return cls(meta["robot"], meta["robot_kwargs"], dt, int(meta["n_u"]),
                       int(meta["n_w"]), int(meta["n_obs"]), a["tip_index"], a["u_low"],
                       a["u_high"], meta["params"], int(meta["seed"]), decays, controlled,
                       large, o, meta["hash"], meta.get("info", {}))
        except KeyError as e:
            raise SSMFileError(f"{path}: data set lacks the field {e}") from None


def load_dataset(path) -> ProbeData:
    """Read a probing data set file (see :meth:`ProbeData.load`)."""
    return ProbeData.load(path)

"""External entries: your own controller, SB3 agent or learned model on the leaderboard.

Four ways in, each giving an :class:`~leaderboard.entries.Entry` of family
``"external"`` that the grid runs like a built-in one:

* :func:`import_entry` -- an import path ``pkg.module:attr`` or ``path/to/file.py:attr``
  of a factory ``factory(env_id) -> Controller`` or of a ``Controller`` subclass
  (``assm-leaderboard --entry``);
* :func:`installed_entries` -- the entry-point group ``assm_gym.entries`` of installed
  packages (``name = "pkg.module:attr"``), named in ``--controllers`` and listed by
  ``--list``;
* :func:`agent_entry` -- a stable-baselines3 zip (``--agent``), raw (trained on the env's
  own observation and action) or with a card beside it (trained on the tracking features
  by ``assm-train``);
* :func:`model_entry` -- the aSSM MPC (or Koopman MPC) on a model file the user learned
  (``--model``), with the closed-loop table's settings for each env.

A spec of the command line is ``[NAME=]TARGET[@WHERE]``: ``NAME`` the row label
(default: the controller's ``name``, else the file or attribute name), ``WHERE`` a comma
list of robots (``double_pendulum``/``pendulum``, ``trunk``, ``short_arm``, ``long_arm``,
hyphens allowed) or env ids (default: every track of the robots the controller allows,
``Controller.robots``). :func:`entry_from` does the same for Python objects (a class, a
factory) in a notebook.

The factories are small picklable objects that import (or load) what they run in the
worker process, so that an entry that does not import fails its own episodes (status
``failed``) and nothing else. ``Entry.source`` hashes what decides the results (the
module's source files, for a file entry also the modules and packages beside it, or the
installed package's version; the settings; the model files) into the episode cache key:
change a gain and the episodes run again. Data files a controller reads itself are not
in the key: ``--rerun-own`` runs your entries again.
"""
from __future__ import annotations

import hashlib
import importlib
import importlib.util
import inspect
import json
import py_compile
import re
import sys
import zipfile
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path

from controllers import Controller

from .entries import ENTRIES, TRACKS, Entry, generalisation_envs, robots_of

GROUP = "assm_gym.entries"
FAMILY = "external"
ROBOTS = ("double_pendulum", "trunk", "short_arm", "long_arm")
ALIASES = {"pendulum": "double_pendulum"}
ALGOS = ("PPO", "SAC", "TD3", "A2C", "DDPG")
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")


class EntryError(ValueError):
    """A spec that cannot be an entry (bad syntax, unknown robot or env, a name clash)."""


# -- hashing what decides a result ---------------------------------------------------------------
def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:16]


def file_sha256(path) -> str:
    """The SHA-256 of a file's bytes (hex)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _package_files(origin: Path, module: str) -> list[Path]:
    """The source files that make ``module`` (its top-level package's ``*.py``, or the one file)."""
    top = module.split(".")[0]
    root = origin
    for _ in module.split(".")[1:]:
        root = root.parent
    if origin.name == "__init__.py":
        root = root.parent
    pkg = root if root.name == top and (root / "__init__.py").is_file() else None
    if pkg is None:
        return [origin]
    files = sorted(pkg.rglob("*.py"))
    return files[:2000]


def importable_files(folder: Path, limit: int = 2000) -> list[Path]:
    """The sources importable from ``folder`` once it is on ``sys.path``: its ``*.py`` files
    and the ``*.py`` of its packages (subfolders with ``__init__.py``), sorted; what a
    file entry's imports can reach beside it (its helper modules)."""
    files = sorted(folder.glob("*.py"))
    for sub in sorted(d for d in folder.iterdir() if (d / "__init__.py").is_file()):
        files += sorted(sub.rglob("*.py"))
        if len(files) > limit:
            break
    return files[:limit]


def _dist_version(module: str) -> str:
    """The installed distribution's name and version that holds ``module``, or ""."""
    try:
        from importlib.metadata import packages_distributions, version
        dists = packages_distributions().get(module.split(".")[0], [])
        return ",".join(f"{d}=={version(d)}" for d in sorted(dists))
    except Exception:
        return ""


def source_digest(files, extra=()) -> str:
    """A hash of the bytes of ``files`` plus the strings of ``extra``."""
    h = hashlib.sha256()
    for p in files:
        p = Path(p)
        h.update(p.name.encode())
        h.update(p.read_bytes() if p.is_file() else b"<missing>")
    for x in extra:
        h.update(str(x).encode())
    return h.hexdigest()[:16]


# -- the picklable factories ---------------------------------------------------------------------
def _instantiate(obj, env_id: str, what: str) -> Controller:
    """A controller from ``obj``: a Controller subclass (called without arguments) or a
    factory (called with the env id); raises TypeError for anything else."""
    if isinstance(obj, type) and issubclass(obj, Controller):
        ctrl = obj()
    elif isinstance(obj, type):
        raise TypeError(f"{what} is the class {obj.__name__}, not a subclass of "
                        "controllers.Controller")
    elif callable(obj):
        ctrl = obj(env_id)
    else:
        raise TypeError(f"{what} is a {type(obj).__name__}, neither a Controller subclass nor "
                        "a factory(env_id) -> Controller")
    if not isinstance(ctrl, Controller):
        raise TypeError(f"{what} returned a {type(ctrl).__name__}, not a controllers.Controller "
                        "(subclass it: reset(spec), act(obs, info) -> input)")
    return ctrl


_LOADED: dict[tuple, object] = {}


@dataclass(frozen=True)
class ImportedFactory:
    """``factory(env_id)`` of an import path, resolved in the process that calls it.

    ``module``: a dotted module name, or ``file``: a ``.py`` path (absolute); ``attr``:
    the factory or class in it; ``digest``: its sources' hash (a changed file is imported
    afresh); ``path``: folders put first on ``sys.path`` before importing; ``name``: the
    entry name the controller gets if its own is the default."""

    module: str
    file: str
    attr: str
    digest: str
    path: tuple[str, ...] = ()
    name: str = ""

    @property
    def target(self) -> str:
        return f"{self.file or self.module}:{self.attr}"

    def resolve(self):
        """The object the import path names (imported once per process and digest)."""
        key = (self.module, self.file, self.attr, self.digest)
        if key not in _LOADED:
            _LOADED[key] = _resolve(self.module, self.file, self.attr, self.path)
        return _LOADED[key]

    def __call__(self, env_id: str) -> Controller:
        ctrl = _instantiate(self.resolve(), env_id, self.target)
        if self.name and getattr(ctrl, "name", "controller") in ("controller", ""):
            ctrl.name = self.name
        return ctrl


def _resolve(module: str, file: str, attr: str, path=()):
    for folder in reversed(path):
        if folder not in sys.path:
            sys.path.insert(0, folder)
    if file:
        p = Path(file)
        if not p.is_file():
            raise FileNotFoundError(f"no file {p}")
        _forget_modules_under(p.parent)     # its helpers, imported afresh as the file is
        stem = re.sub(r"\W", "_", p.stem)
        name = f"assm_entry_{stem}_{_sha(str(p).encode())[:8]}"
        spec = importlib.util.spec_from_file_location(name, p)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod      # dataclasses and pickling look the module up
        try:   # compiled from the source itself: no stale __pycache__ after a quick edit
            exec(compile(p.read_bytes(), str(p), "exec"), mod.__dict__)
        except BaseException:
            sys.modules.pop(name, None)
            raise
    else:
        mod = importlib.import_module(module)
        origin = getattr(mod, "__file__", None)
        if origin and _ORIGINS.get(module) not in (None, _file_hash(origin)):
            mod = importlib.reload(mod)   # the file changed since this process imported it
        if origin:
            _ORIGINS[module] = _file_hash(origin)
    obj = mod
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            names = [n for n in vars(mod) if not n.startswith("_")]
            raise AttributeError(f"{file or module} has no {attr!r}; it defines: "
                                 f"{', '.join(names[:20])}") from None
    return obj


_ORIGINS: dict[str, str] = {}


def _forget_modules_under(folder: Path) -> None:
    """Drop from ``sys.modules`` the plain top-level modules loaded from files directly in
    ``folder`` (a file entry's helper modules), so that a process that resolves the entry
    again sees their edits. Packages are kept (this package's own among them: an entry
    file at the repository root must not re-import ``controllers``)."""
    folder = folder.resolve()
    for name, mod in list(sys.modules.items()):
        origin = getattr(mod, "__file__", None)
        if (origin and "." not in name and not name.startswith("assm_entry_")
                and not hasattr(mod, "__path__") and Path(origin).resolve().parent == folder):
            del sys.modules[name]


def _checked_bytecode(files) -> None:
    """Compile ``files`` to hash-checked bytecode (PEP 552), so that importing them runs the
    source that was hashed into the cache key: a timestamp-checked ``__pycache__`` file is
    taken as current when the source's mtime (whole seconds) and size are unchanged, e.g.
    after an edit of one digit within the second of the last import. A file whose cached
    bytecode already checks its current source is skipped; one that does not compile, or
    whose folder cannot be written, is left to the import."""
    for f in files:
        if Path(f).suffix != ".py":
            continue
        try:
            cached = Path(importlib.util.cache_from_source(str(f)))
            head = b""
            if cached.is_file():
                with cached.open("rb") as fh:     # the header: magic, flags, source hash
                    head = fh.read(16)
            if (head[:4] == importlib.util.MAGIC_NUMBER and int.from_bytes(head[4:8], "little") == 3
                    and head[8:16] == importlib.util.source_hash(Path(f).read_bytes())):
                continue                       # hash-based, checked, and of this source
            py_compile.compile(str(f), doraise=True,
                               invalidation_mode=py_compile.PycInvalidationMode.CHECKED_HASH)
        except (py_compile.PyCompileError, OSError, ValueError):
            pass


def _file_hash(path) -> str:
    try:
        return _sha(Path(path).read_bytes())
    except OSError:
        return ""


@dataclass(frozen=True)
class ObjectFactory:
    """``factory(env_id)`` of a Python object (a Controller subclass or a factory), for
    the Python API: pickled by value (cloudpickle) where it goes to a worker."""

    obj: object
    name: str = ""

    def __call__(self, env_id: str) -> Controller:
        ctrl = _instantiate(self.obj, env_id, getattr(self.obj, "__qualname__", repr(self.obj)))
        if self.name and getattr(ctrl, "name", "controller") in ("controller", ""):
            ctrl.name = self.name
        return ctrl


@dataclass(frozen=True)
class AgentFactory:
    """``factory(env_id)`` of a stable-baselines3 zip: :class:`~controllers.SB3Policy` on
    the raw model, or on the card's tracking features where ``card`` is set."""

    path: str
    algo: str
    card: bool
    name: str
    deterministic: bool = True

    def __call__(self, env_id: str) -> Controller:
        from controllers.sb3_policy import SB3Policy
        if self.card:
            from baselines.rl.agents import load_agent
            model, card = load_agent(self.path)
            return SB3Policy(model, name=self.name, card=card, deterministic=self.deterministic)
        import stable_baselines3
        cls = getattr(stable_baselines3, self.algo)
        model = cls.load(self.path, device="cpu")
        return SB3Policy(model, name=self.name, deterministic=self.deterministic)


@dataclass(frozen=True)
class ModelFactory:
    """``factory(env_id)`` of a learned model file: the aSSM MPC (an ``assm_model`` file of
    any variant) or the Koopman MPC (a ``koopman_model`` file), with the closed-loop table's
    tuned settings of that model for the env's (robot, task family)."""

    path: str
    kind: str
    name: str
    preset: str = "tuned"

    def __call__(self, env_id: str) -> Controller:
        from controllers.mpc import MPC, closed_loop, env_family
        robot, family = env_family(env_id)
        if self.kind == "koopman_model":
            from baselines.koopman import KoopmanModel
            model = KoopmanModel.load(self.path)
            _check_robot(model.robot, robot, self.path)
            return MPC(model, closed_loop(robot, family, self.preset, model="koopman").settings,
                       name=self.name)
        from controllers import ASSMMPC, load_model
        model = load_model(self.path)
        _check_robot(model.robot_, robot, self.path)
        return ASSMMPC(model, closed_loop(robot, family, self.preset, model=model.variant).settings,
                       name=self.name)


def _check_robot(model_robot: str, robot: str, path) -> None:
    if model_robot != robot:
        raise ValueError(f"{path} was learned on the {model_robot}, this env runs the {robot}")


# -- specs --------------------------------------------------------------------------------------
def split_spec(spec: str) -> tuple[str | None, str, str | None]:
    """``[NAME=]TARGET[@WHERE]`` -> (name, target, where)."""
    name, where = None, None
    head, sep, tail = spec.partition("@")
    if sep:
        where = tail
    if "=" in head:
        name, head = head.split("=", 1)
        if not _NAME.match(name):
            raise EntryError(f"entry name {name!r}: letters, digits and . _ + - only")
    if not head:
        raise EntryError(f"{spec!r}: no import path, zip or model file")
    return name, head, where


def _robot(word: str) -> str:
    w = ALIASES.get(word.replace("-", "_"), word.replace("-", "_"))
    if w not in ROBOTS:
        raise EntryError(f"unknown robot {word!r}; valid: {', '.join(ROBOTS)} (pendulum for "
                         "double_pendulum), or env ids")
    return w


def envs_where(where: str | None, robots) -> tuple[str, ...]:
    """The env ids an entry runs on: those ``where`` names (robots or env ids, comma
    separated), else every track of ``robots`` (None: every track)."""
    from controllers.mpc import env_family

    from .entries import RANDOM_ENVS
    if not where:
        return tuple(e for e in TRACKS if robots is None or env_family(e)[0] in robots)
    known = list(TRACKS) + list(RANDOM_ENVS.values())
    out: list[str] = []
    for word in (w.strip() for w in where.split(",") if w.strip()):
        env = word if word.startswith("assm_gym/") else f"assm_gym/{word}"
        if env in known:
            out.append(env)
        else:
            try:
                robot = _robot(word)
            except EntryError:
                raise EntryError(f"{word!r} is neither a robot ({', '.join(ROBOTS)}) nor an "
                                 f"env id ({', '.join(e.split('/')[-1] for e in known)})") from None
            out += [e for e in TRACKS if env_family(e)[0] == robot]
    return tuple(dict.fromkeys(out))


def _kebab(word: str) -> str:
    return word.replace("_", "-").lower()


def _default_name(obj, module: str, attr: str) -> str:
    own = getattr(obj, "name", None)
    if isinstance(obj, type) and isinstance(own, str) and own and own != Controller.name:
        return own
    if attr in ("make_controller", "factory", "make", "controller", "entry"):
        return _kebab(module.split(".")[-1].split("/")[-1].removesuffix(".py"))
    return _kebab(attr.split(".")[-1])


def _probe(factory, obj) -> tuple[tuple[str, ...] | None, bool, str]:
    """(robots, privileged, error) of an entry, read from its class or one controller the
    factory builds for the first track (its ``robots`` and ``privileged``)."""
    if isinstance(obj, type) and issubclass(obj, Controller):
        return getattr(obj, "robots", None), bool(getattr(obj, "privileged", False)), ""
    if hasattr(obj, "robots"):
        return tuple(obj.robots) if obj.robots else None, bool(getattr(obj, "privileged", False)), ""
    try:
        ctrl = factory(TRACKS[0])
    except Exception as exc:          # its episodes then fail with the same error
        return None, False, f"{type(exc).__name__}: {exc}"
    robots = getattr(ctrl, "robots", None)
    return (tuple(robots) if robots else None), bool(getattr(ctrl, "privileged", False)), ""


def _entry(name, factory, where, robots, privileged, source, origin, kind, files=(),
           budget=None) -> Entry:
    envs = envs_where(where, robots)
    if where and robots:
        from controllers.mpc import env_family
        bad = list(dict.fromkeys(env_family(e)[0] for e in envs if env_family(e)[0] not in robots))
        if bad:
            raise EntryError(f"{name}: @{where} names the {', '.join(bad)}, but it runs on the "
                             f"{', '.join(robots)} only (its robots)")
    if not envs:
        raise EntryError(f"{name}: no track of {where or robots}")
    return Entry(name, factory, envs, privileged=privileged, budget=budget, family=FAMILY,
                 models=_Files(tuple(str(f) for f in files)), source=source, origin=origin,
                 kind=kind)


@dataclass(frozen=True)
class _Files:
    """``models(env_id)``: the same files on every env (picklable)."""

    paths: tuple[str, ...]

    def __call__(self, env_id: str) -> list[Path]:
        return [Path(p) for p in self.paths]


def import_entry(spec: str, cwd: Path | None = None, kind: str = "entry") -> Entry:
    """The entry of ``[NAME=]IMPORT_PATH[@WHERE]`` (``pkg.module:attr`` or
    ``path/to/file.py:attr``). Raises :class:`EntryError` for a bad spec; an import path
    that does not import gives an entry whose episodes fail with the error."""
    name, target, where = split_spec(spec)
    cwd = Path(cwd or Path.cwd()).resolve()
    if ":" not in target:
        raise EntryError(f"{target!r}: give MODULE:ATTR or FILE.py:ATTR (e.g. "
                         "examples/my_pd.py:make_controller)")
    left, attr = target.rsplit(":", 1)
    is_file = left.endswith(".py") or "/" in left or "\\" in left
    file = str((cwd / left).resolve()) if is_file else ""
    module = "" if is_file else left
    files: list[Path] = []
    version = ""
    if is_file:
        files = [Path(file)] + [f for f in importable_files(Path(file).parent) if f != Path(file)]
    else:
        if str(cwd) not in sys.path:      # as the import will have it (ImportedFactory.path)
            sys.path.insert(0, str(cwd))
        try:
            found = importlib.util.find_spec(module.split(".")[0]) and \
                importlib.util.find_spec(module)
        except (ImportError, ValueError):
            found = None
        if found is not None and found.origin and found.origin not in ("built-in", "frozen"):
            files = _package_files(Path(found.origin), module)
        version = _dist_version(module)
        if len(files) == 1 and not version:    # a lone module beside others, not installed
            files += [f for f in importable_files(files[0].parent) if f != files[0]]
    digest = source_digest(files, (target, version))
    if not version:           # a local module or file: its bytecode checked by content
        _checked_bytecode(files)
    # like ``python file.py``: the file's own folder first, then the working directory
    path = tuple(dict.fromkeys(([str(Path(file).parent)] if is_file else []) + [str(cwd)]))
    factory = ImportedFactory(module, file, attr, digest, path)
    error = ""
    try:
        obj = factory.resolve()
    except Exception as exc:
        obj, error = None, f"{type(exc).__name__}: {exc}"
    base = Path(left).stem if is_file else left
    name = name or (_default_name(obj, base, attr) if obj is not None else _kebab(attr))
    factory = replace(factory, name=name)
    robots, privileged, probe_error = (None, False, error) if obj is None else _probe(factory, obj)
    source = source_digest([], (digest, name, where or "", kind))
    entry = _entry(name, factory, where, robots, privileged, source,
                   f"{target}" + (f" ({version})" if version else ""), kind, budget=None)
    BROKEN.pop(entry.name, None)
    if probe_error:
        BROKEN[entry.name] = probe_error
    return entry


#: entry name -> the error its import path (or its factory, for the first track) raised in
#: the main process: its episodes will fail with it (``assm-leaderboard`` says so up front)
BROKEN: dict[str, str] = {}


def entry_from(obj, name: str | None = None, where: str | None = None) -> Entry:
    """The entry of a Python object (a Controller subclass or a factory ``f(env_id)``),
    for a notebook; its source code (or its module file) is hashed into the cache key."""
    if isinstance(obj, Entry):
        return obj
    try:
        src = inspect.getsource(obj)
    except (OSError, TypeError):
        src = repr(obj)
    module = getattr(obj, "__module__", "") or ""
    qual = getattr(obj, "__qualname__", type(obj).__name__)
    name = name or _default_name(obj, module or qual, qual)
    factory = ObjectFactory(obj, name)
    robots, privileged, _ = _probe(factory, obj)
    source = source_digest(_object_files(obj, module), (src, module, qual, name, where or ""))
    return _entry(name, factory, where, robots, privileged, source, f"{module}:{qual}", "python")


def _object_files(obj, module: str) -> list[Path]:
    """The files whose code an object can use, hashed as an imported entry's are: its
    module's package, or its file with the modules beside it (a script's module-level
    constants and helpers, not only the class body)."""
    try:
        origin = inspect.getsourcefile(obj)
    except TypeError:
        origin = None
    if not origin or not Path(origin).is_file():
        return []
    origin = Path(origin)
    files = _package_files(origin, module) if module and module != "__main__" else [origin]
    if len(files) == 1:
        files += [f for f in importable_files(origin.parent) if f != origin]
    return files


# -- entry points ---------------------------------------------------------------------------------
def entry_points() -> dict[str, str]:
    """Installed packages' entries: name -> import path (group ``assm_gym.entries``)."""
    from importlib.metadata import entry_points as eps
    return {ep.name: ep.value for ep in eps(group=GROUP)}


def installed_entries(names=None) -> dict[str, Entry]:
    """The entries of the entry-point group (``names``: only those), loaded."""
    found = entry_points()
    return {n: import_entry(f"{n}={v}", kind="entry-point") for n, v in found.items()
            if names is None or n in names}


# -- SB3 agents ---------------------------------------------------------------------------------
def zip_algorithm(path) -> str:
    """The SB3 algorithm of a saved model, read from its zip's ``data`` (the policy class's
    module, e.g. ``stable_baselines3.ppo.policies``). Raises :class:`EntryError`."""
    try:
        with zipfile.ZipFile(path) as z:
            data = json.loads(z.read("data").decode())
    except (OSError, KeyError, zipfile.BadZipFile, json.JSONDecodeError) as exc:
        raise EntryError(f"{path}: not a stable-baselines3 model zip ({exc})") from None
    module = str(data.get("policy_class", {}).get("__module__", ""))
    m = re.match(r"(?:sb3_contrib|stable_baselines3)\.(\w+)\.", module)
    algo = m.group(1).upper() if m else ""
    if algo == "TD3" and data.get("policy_delay") == 1 and data.get("target_policy_noise") == 0:
        algo = "DDPG"                     # DDPG is TD3 with these two settings
    elif algo == "COMMON":                # the on-policy ones share ActorCriticPolicy
        algo = "PPO" if "clip_range" in data else "A2C" if "gae_lambda" in data else ""
    if algo not in ALGOS:
        raise EntryError(f"{path}: cannot tell the algorithm from its policy class "
                         f"({module or 'none'}); give --agent-algo, one of {', '.join(ALGOS)}")
    return algo


@lru_cache(maxsize=None)
def _layouts() -> dict[str, tuple]:
    """robot -> (observation shape, n_u, u_low, u_high) of its envs (the default preview)."""
    import inspect as _inspect

    from assm_gym.envs.tracking import TrackingEnv
    from assm_gym.robots import make_robot
    preview = _inspect.signature(TrackingEnv.__init__).parameters["preview"].default
    out = {}
    for robot in ROBOTS:
        r = make_robot(robot)
        out[robot] = ((r.n_w * (2 + len(preview)),), r.n_u, tuple(map(float, r.u_low)),
                      tuple(map(float, r.u_high)))
    return out


def _agent_robots(path: Path, algo: str) -> tuple[str, ...]:
    """The robots whose observation and action box a raw agent fits."""
    import numpy as np
    import stable_baselines3
    model = getattr(stable_baselines3, algo).load(path, device="cpu")
    obs, act = model.observation_space.shape, model.action_space
    fit = tuple(r for r, (o, n_u, lo, hi) in _layouts().items()
                if o == obs and act.shape == (n_u,) and np.allclose(act.low, lo)
                and np.allclose(act.high, hi))
    if not fit:
        raise EntryError(f"{path}: a model observing {obs} with actions {act} fits no robot's "
                         f"env (observation, input box: "
                         + "; ".join(f"{r} {o}, {n} inputs [{lo[0]:g}, {hi[0]:g}]"
                                     for r, (o, n, lo, hi) in _layouts().items())
                         + "); trained on our tracking features? put its card (path.json) beside it")
    return fit


def agent_entry(spec: str, algo: str | None = None, cwd: Path | None = None) -> Entry:
    """The entry of ``[NAME=]PATH.zip[@WHERE]``: a stable-baselines3 model, raw (trained on
    the env's own observation and physical action box; the robots it fits are found from
    its spaces) or with its card ``PATH.json`` (trained by ``assm-train`` on the tracking
    features; the card names the robot). ``algo``: the SB3 class (default: read from the
    zip)."""
    name, target, where = split_spec(spec)
    path = (Path(cwd or Path.cwd()) / target).resolve()
    if path.suffix != ".zip" or not path.is_file():
        raise EntryError(f"--agent {target}: no such .zip file")
    if algo is not None and algo.upper() not in ALGOS:
        raise EntryError(f"--agent-algo {algo!r}; valid: {', '.join(ALGOS)}")
    algo = algo.upper() if algo else zip_algorithm(path)
    card_path = path.with_suffix(".json")
    card = None
    if card_path.is_file():
        from baselines.rl.agents import CARD_FORMAT
        c = json.loads(card_path.read_text())
        card = c if c.get("format") == CARD_FORMAT else None
    files = [path] + ([card_path] if card else [])
    if card:
        robots, budget = (card["robot"],), f"{card.get('algorithm', algo)} {card.get('steps', '?')} steps"
    else:
        robots, budget = _agent_robots(path, algo), "user-trained"
    name = name or _kebab(f"{path.stem}-{algo}")
    factory = AgentFactory(str(path), algo, card is not None, name)
    source = source_digest(files, (algo, name, where or "", "card" if card else "raw"))
    return _entry(name, factory, where, robots, False, source, str(path), "agent", files, budget)


# -- learned models ------------------------------------------------------------------------------
def model_kind(path) -> tuple[str, dict]:
    """(``assm_model`` or ``koopman_model``, the header) of a model file."""
    import numpy as np
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(z["__meta__"].tobytes().decode())
    except Exception as exc:
        raise EntryError(f"--model {path}: not an assm-gym model file ({type(exc).__name__}: "
                         f"{exc}); learn one with assm-learn or assm-koopman") from None
    kind = meta.get("kind")
    if kind not in ("assm_model", "koopman_model"):
        raise EntryError(f"--model {path}: a {kind!r} file; valid: an aSSM model "
                         "(assm-learn) or a Koopman model (assm-koopman)")
    return kind, meta


def model_entry(spec: str, cwd: Path | None = None) -> Entry:
    """The entry of ``[NAME=]PATH.npz[@WHERE]``: the aSSM MPC on a model file of any
    variant (``assm-learn``), or the Koopman MPC on an ``assm-koopman`` file, each with the
    closed-loop table's tuned settings of its model for each env; it runs on the tracks
    of the robot the model was learned on."""
    name, target, where = split_spec(spec)
    path = (Path(cwd or Path.cwd()) / target).resolve()
    if not path.is_file():
        raise EntryError(f"--model {target}: no such file")
    kind, meta = model_kind(path)
    robot = meta.get("robot")
    if robot not in ROBOTS:
        raise EntryError(f"--model {target}: learned on {robot!r}, not a robot of the "
                         f"leaderboard ({', '.join(ROBOTS)})")
    variant = meta.get("variant", "adiabatic")
    prefix = "koopman-mpc" if kind == "koopman_model" else \
        {"adiabatic": "assm-mpc"}.get(variant, f"assm-mpc-{variant}")
    name = name or f"{prefix}-{_kebab(path.stem)}"
    factory = ModelFactory(str(path), kind, name)
    source = source_digest([path], (kind, name, where or ""))
    entry = _entry(name, factory, where, (robot,), False, source, str(path), "model", [path],
                   "user-learned model")
    if kind == "assm_model":
        _check_static_map(entry, target, variant, meta.get("settings", {}).get("grid", "tip"))
    return entry


def _check_static_map(entry: Entry, target: str, variant: str, grid: str) -> None:
    """Refuse, before any episode, an aSSM model without a static map (gridded on reduced
    coordinates, as ``assm-learn``'s QPR models of the trunk are) where the tuned row of its
    variant penalises the deviation from the learned static inputs (``input_cost="target"``):
    on the entry's tracks and the generalisation grid's envs it runs on in ``--full``."""
    from controllers.mpc import closed_loop, env_family

    if variant == "zeroth" or grid == "tip":
        return
    envs = list(entry.envs) + generalisation_envs([entry])
    bad = [e for e in envs if closed_loop(*env_family(e), "tuned", model=variant)
           .settings.cost.input_cost == "target"]
    if bad:
        ok = [e.split("/")[-1] for e in envs if e not in bad]
        raise EntryError(
            f"--model {target}: its {variant} model has no static map (grid={grid!r}), and "
            f"the tuned {variant} row on {', '.join(e.split('/')[-1] for e in bad)} penalises the "
            f"deviation from the learned static inputs (input_cost='target'); give a model "
            f"gridded on the static tip (assm-learn's MIDW file, or --qpr-grid tip)"
            + (f", or run this one where it can: {target}@{','.join(ok)}" if ok else ""))


def check_names(external, builtin=ENTRIES) -> None:
    """Raise :class:`EntryError` where an external entry takes a built-in name or two
    external entries share one."""
    seen: dict[str, str] = {}
    for e in external:
        if e.name in builtin:
            raise EntryError(f"entry name {e.name!r} is a built-in entry's; give another with "
                             f"NAME=... (built-in: {', '.join(builtin)})")
        if e.name in seen:
            raise EntryError(f"two entries named {e.name!r} ({seen[e.name]} and {e.origin}); "
                             "name one with NAME=...")
        seen[e.name] = e.origin


def describe(entry: Entry) -> str:
    """One line: name, where it runs, what it is."""
    where = ", ".join(robots_of(entry))
    what = entry.origin or entry.family
    if isinstance(entry.factory, ImportedFactory):
        try:
            entry.factory.resolve()
        except Exception as exc:
            what += f" -- does not import: {type(exc).__name__}: {exc}"
    return f"{entry.name:24s} {where:44s} {what}"

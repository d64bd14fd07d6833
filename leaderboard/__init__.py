"""The leaderboard: every controller on every task, through the one harness.

``from leaderboard import evaluate`` runs it from Python (:mod:`leaderboard.api`);
``leaderboard.external.entry_from`` makes an entry of a Controller class or factory.
"""


def __getattr__(name):        # lazy: importing the package stays cheap
    if name in ("evaluate", "Board"):
        from . import api
        return getattr(api, name)
    raise AttributeError(f"module 'leaderboard' has no attribute {name!r}")

"""Training curves of shipped agents: held-out evaluation ISE and return against steps."""
from __future__ import annotations

import json
from pathlib import Path

from .agents import drawn_robots

FIGURES = Path(__file__).resolve().parents[2] / "benchmarks" / "figures"


def training_curve(card_path: str | Path, out: str | Path | None = None) -> Path:
    """Plot a card's evaluation log to ``benchmarks/figures/rl_<robot>_training.png``."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    card = json.loads(Path(card_path).read_text())
    rows = card["evaluations"]
    steps = [r["steps"] for r in rows]
    out = Path(out or FIGURES / f"rl_{card['robot']}_training.png")
    n = len(card["evaluation"]["seeds"])
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.6), constrained_layout=True)
    a.semilogy(steps, [r["ise"] for r in rows], "o-", label=card["algorithm"])
    a.axhline(rows[0]["zero_input_ise"], color="k", ls="--", label="zero input")
    a.set(xlabel="env steps", ylabel=f"ISE [{card['observation']['units']}$^2$ s]",
          title=f"{card['env_id']}: held-out ISE ({n} track{'s' if n > 1 else ''})"
          + (f"\n{drawn}" if (drawn := drawn_robots(card)) else ""))
    b.plot(steps, [r["return"] for r in rows], "o-", label=card["algorithm"])
    b.axhline(rows[0]["zero_input_return"], color="k", ls="--", label="zero input")
    b.set(xlabel="env steps", ylabel="episode return (env reward)", title="held-out return")
    if card.get("shipped") == "best":
        a.axvline(card["steps"], color="C2", lw=0.8, label="shipped")
    from matplotlib.ticker import FuncFormatter, MaxNLocator
    for ax in (a, b):
        ax.grid(alpha=0.3)
        ax.legend()
        ax.xaxis.set_major_locator(MaxNLocator(6, integer=True))
        ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x / 1000:g}k" if x else "0"))
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.stem + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(out)
    return out

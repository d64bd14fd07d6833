"""The leaderboard CLI writes its table, CSV and plot."""
import csv

import pytest

from leaderboard.cli import main


def test_leaderboard_writes_files(tmp_path, capsys):
    assert main(["--out", str(tmp_path), "--seeds", "0",
                 "--envs", "DoublePendulum-Track-v0", "ShortArm-Trifolium-v0"]) == 0
    md = (tmp_path / "leaderboard.md").read_text()
    rows = list(csv.DictReader((tmp_path / "leaderboard.csv").open()))
    assert {r["controller"] for r in rows} >= {"quasi-static-pd", "zero-input"}
    ref = [r for r in rows if r["controller"] == "quasi-static-pd"][0]
    zero = [r for r in rows if r["controller"] == "zero-input"][0]
    assert float(ref["relative_ise"]) == 1.0 and float(zero["relative_ise"]) > 100
    assert "DoublePendulum-Track-v0" in md
    assert (tmp_path / "paths.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_leaderboard_rejects_unknown_controller(tmp_path):
    with pytest.raises(SystemExit):
        main(["--out", str(tmp_path), "--controllers", "nope"])

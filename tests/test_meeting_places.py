"""benchmarks.runners.meeting_places: where grid_meet_v2 players meet, from the env's own end-of-episode cells."""

import json

import pytest

from benchmarks.reports import table5_report
from benchmarks.runners import meeting_places
from sb3_fdmarl import FDMARL
from sb3_fdmarl.envs import grid_meet_v2


def test_quarters_and_corner_distances():
    assert [meeting_places.quarter(cell, 8) for cell in ((0, 0), (0, 7), (7, 0), (4, 4))] == ["NW", "NE", "SW", "SE"]
    assert meeting_places.corner_distance((7, 6), 8) == 1 and meeting_places.corner_distance((3, 4), 8) == 6
    ends = [(True, (7, 7)), (True, (6, 5)), (True, (0, 1)), (False, (3, 3))]
    summary = meeting_places.summary(ends, 8)
    assert summary["success"] == 0.75 and summary["top_quarter"] == "SE"
    assert summary["top_quarter_share"] == pytest.approx(2 / 3) and summary["mean_corner_distance"] == pytest.approx(4 / 3)


def test_players_record_one_end_per_episode_and_the_page_shows_them(tmp_path, monkeypatch):
    seeds = [100_000 + episode for episode in range(6)]
    corner = meeting_places.play_reference("corner", 8, {}, seeds)
    assert len(corner) == 6 and all(0 <= row < 8 and 0 <= col < 8 for _, (row, col) in corner)
    team = FDMARL("LstmCommPolicy", lambda: grid_meet_v2.parallel_env(size=8), n_envs=2, comm_dim=2, seed=0)
    team.save(tmp_path / "team")
    ends = meeting_places.play_team(tmp_path / "team", 8, {}, seeds)
    assert len(ends) == 6
    report = {"players": {"untrained": {"kind": "team", **meeting_places.summary(ends, 8)}}}
    monkeypatch.setattr(table5_report, "RESULTS_DIR", tmp_path)
    (tmp_path / "meeting_places_8x8_nodist_both_seed0.json").write_text(json.dumps(report))
    row = table5_report.meeting_lines()[2]
    assert row.startswith("| `8x8_nodist_both_seed0` | untrained | ")

"""The disk cache of the plan's predicted coverage: a result computed once per set of arguments and code,
read back with the types a fresh one has, recomputed when anything it depends on changes or the file is bad."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from coopnav.analysis import prediction_cache
from services.sim.terrain import Terrain

SURVEY = SimpleNamespace(track=np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 40.0]]), survey_from=1, usable_swath_m=50.0,
                         usable_half_angle_rad=0.87, plan_lines=1)  # fmt: skip


def seafloor(depth_m: float = 40.0) -> Terrain:
    return Terrain(np.full((5, 6), depth_m), 10.0, -20.0, -20.0)


class Counting:
    def __init__(self):
        self.calls = 0

    def __call__(self, survey, terrain, altitude_m, *rest) -> dict:
        self.calls += 1
        return {"coverage_pct": 99.5, "depth_m": float(terrain.depth[0, 0]), "line_pairs": [{"at_m": (1.0, 2.0)}]}


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("COOPNAV_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache"


def test_a_result_is_computed_once_and_read_back_with_the_fresh_ones_types(cache):
    compute = Counting()
    first = prediction_cache.cached(compute, SURVEY, seafloor(), 25.0, None, 256)
    again = prediction_cache.cached(compute, SURVEY, seafloor(), 25.0, None, 256)
    assert compute.calls == 1 and first == again == {"coverage_pct": 99.5, "depth_m": 40.0,
                                                      "line_pairs": [{"at_m": [1.0, 2.0]}]}  # fmt: skip
    assert len(list((cache / "planned_coverage").glob("*.json"))) == 1


def test_another_seafloor_survey_or_figure_is_another_result(cache):
    compute = Counting()
    prediction_cache.cached(compute, SURVEY, seafloor(), 25.0, None, 256)
    assert prediction_cache.cached(compute, SURVEY, seafloor(41.0), 25.0, None, 256)["depth_m"] == 41.0
    moved = SimpleNamespace(**{**vars(SURVEY), "track": SURVEY.track + [0.0, 1.0]})
    prediction_cache.cached(compute, moved, seafloor(), 25.0, None, 256)
    prediction_cache.cached(compute, SURVEY, seafloor(), 25.0, None, 128)
    assert compute.calls == 4


def test_two_functions_of_the_same_arguments_keep_their_own_results(cache):
    def narrowest(survey, terrain, *rest) -> float:
        return 4.7

    compute = Counting()
    assert prediction_cache.cached(narrowest, SURVEY, seafloor(), 25.0) == 4.7
    assert prediction_cache.cached(compute, SURVEY, seafloor(), 25.0)["coverage_pct"] == 99.5
    assert prediction_cache.cached(narrowest, SURVEY, seafloor(), 25.0) == 4.7 and compute.calls == 1


def test_an_edit_to_the_code_that_computes_it_is_a_new_key(tmp_path, monkeypatch):
    (tmp_path / "code.py").write_text("SAMPLE_M = 0.5\n")
    monkeypatch.setattr(prediction_cache, "ROOT", tmp_path)
    monkeypatch.setattr(prediction_cache, "CODE", ("code.py",))
    before = prediction_cache.key(SURVEY, seafloor(), 25.0)
    (tmp_path / "code.py").write_text("SAMPLE_M = 0.25\n")
    assert prediction_cache.key(SURVEY, seafloor(), 25.0) != before


def test_the_real_code_files_exist():
    assert all((prediction_cache.ROOT / name).is_file() for name in prediction_cache.CODE)


def test_a_bad_file_is_recomputed_and_an_unwritable_cache_still_answers(cache, tmp_path, monkeypatch):
    compute = Counting()
    prediction_cache.cached(compute, SURVEY, seafloor(), 25.0)
    (path,) = (cache / "planned_coverage").glob("*.json")
    path.write_text('{"coverage_pct": 99')  # cut short
    assert prediction_cache.cached(compute, SURVEY, seafloor(), 25.0)["coverage_pct"] == 99.5 and compute.calls == 2
    assert prediction_cache.cached(compute, SURVEY, seafloor(), 25.0)["coverage_pct"] == 99.5 and compute.calls == 2
    (tmp_path / "file").write_text("")
    monkeypatch.setenv("COOPNAV_CACHE_DIR", str(tmp_path / "file"))  # a file where the folder should be
    unwritable = prediction_cache.stats["unwritable"]
    assert prediction_cache.cached(compute, SURVEY, seafloor(), 26.0)["depth_m"] == 40.0
    assert prediction_cache.stats["unwritable"] == unwritable + 1


def test_an_empty_cache_dir_turns_it_off(monkeypatch):
    monkeypatch.setenv("COOPNAV_CACHE_DIR", "")
    compute = Counting()
    prediction_cache.cached(compute, SURVEY, seafloor(), 25.0)
    prediction_cache.cached(compute, SURVEY, seafloor(), 25.0)
    assert compute.calls == 2 and prediction_cache.cache_dir() is None


def test_a_recordings_prediction_is_the_same_from_the_cache(cache):
    """The real prediction over a small relief: cached, it reads back equal to a fresh computation."""
    from coopnav.analysis.coverage_predict import predicted_coverage
    from coopnav.analysis.path_following import PlannedSurvey

    north, east = np.meshgrid(np.arange(40) * 5.0, np.arange(40) * 5.0, indexing="ij")
    terrain = Terrain(40.0 + 3.0 * np.sin(north / 30.0) * np.cos(east / 25.0), 5.0, 0.0, 0.0)
    survey = PlannedSurvey(np.array([[20.0, 60.0], [20.0, 60.0], [180.0, 60.0], [180.0, 110.0], [20.0, 110.0]]), 1,
                           60.0, np.radians(50.0), 2)  # fmt: skip
    args = (survey, terrain, 20.0, None, 64, np.radians(60.0), 120.0, np.radians(30.0))
    fresh = predicted_coverage(*args)
    assert fresh and prediction_cache.cached(predicted_coverage, *args) == prediction_cache.cached(predicted_coverage, *args)
    import json

    assert prediction_cache.cached(predicted_coverage, *args) == json.loads(json.dumps(fresh))
    assert prediction_cache.stats["hits"] >= 2

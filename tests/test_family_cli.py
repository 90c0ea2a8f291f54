"""``analyze``, ``simulate`` and ``verify`` with ``--env``: the quarter and the full car from the command line."""

import json

import pytest

from halfcar_gym.analysis import family as fa
from halfcar_gym.cli import main
from halfcar_gym.physics import vehicles


def _json(capsys):
    return json.loads(capsys.readouterr().out)


def test_analyze_the_full_car_gives_the_family_analysis(capsys):
    assert main(["analyze", "--env", "halfcar_gym/FullCarMR-v0", "--tracks", "independent", "--speeds", "12",
                 "--current-front", "0.4", "--current-rear", "1.1", "--json"]) == 0
    [row] = _json(capsys)
    ref = fa.equivalent_linearization(vehicles.full_car(), 12.0, (0.4, 0.4, 1.1, 1.1), tracks="independent")
    assert row["currents"] == [0.4, 0.4, 1.1, 1.1] and row["rms"] == pytest.approx(ref.rms, rel=1e-12)


def test_simulate_and_verify_the_quarter_car(capsys):
    assert main(["simulate", "--env", "QuarterCarMR-v0", "--speed", "15", "--realizations", "3", "--duration", "4",
                 "--transient", "1", "--json"]) == 0
    out = _json(capsys)
    assert set(out["rms"]) == {"heave_acc", "stroke", "tire", "force"} and out["realizations"] == 3
    main(["verify", "--env", "QuarterCarMR-v0", "--speeds", "10", "--currents", "1.5", "--realizations", "4",
          "--duration", "8", "--transient", "2", "--json"])
    out = _json(capsys)
    assert len(out["rows"]) == 1 and set(out["rows"][0]["within"]) == {"heave_acc", "stroke", "tire", "force"}


def test_tracks_of_a_one_track_vehicle_is_refused(capsys):
    assert main(["analyze", "--env", "QuarterCarMR-v0", "--tracks", "isotropic"]) == 2
    assert "--tracks applies to --env FullCarMR-v0 only" in capsys.readouterr().err

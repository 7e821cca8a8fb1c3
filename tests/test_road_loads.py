"""The plant's road loads against FASTSim 3 (NREL's vehicle simulator, an independent code),
through tools/fastsim_check.py: the same car, motion and grade, each energy of the plant's
ledger (drag, rolling, climbing, kinetic) equal to FASTSim's within 0.2 % of the segment's
drag + rolling energy. Short segments of a climbing trip and of a trip that starts rolling."""

import sys

import pytest

from conftest import BAGS, ROOT
from phev_core.quasi_static import fit_quasi_static_model
from phev_core.trip import trip_segment
from phev_core.trip_bag import read_trip_bag
from phev_core.vehicle import default_vehicle_path, load_vehicle

sys.path.insert(0, str(ROOT / 'tools'))
from fastsim_check import compare  # noqa: E402


@pytest.mark.parametrize('route, trip_name', [('hilly_cd', 'trip_059'), ('gothenburg_commute', 'synthetic_00')])
def test_the_plants_road_loads_are_fastsims(route, trip_name):
    model = fit_quasi_static_model(load_vehicle(default_vehicle_path()))
    trip = trip_segment(read_trip_bag(BAGS / route / trip_name), 240.0)
    rows, density = compare(model, trip)
    dissipated = rows['aero'][1] + rows['rolling'][1]
    assert dissipated > 0.1e6 and abs(rows['climbing'][1]) > 1e3, rows
    for term, (plant, fastsim) in rows.items():
        assert abs(plant - fastsim) <= 0.002 * dissipated, (term, plant, fastsim, dissipated)
    assert 1.1 < density < 1.2          # FASTSim's default air (22 C at 180 m), not the vehicle's 1.2

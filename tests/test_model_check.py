"""The quasi-static model (what every plan is computed on) against the plant (what every
strategy is judged on), along the plant's own trajectory on a real trip segment."""

import pytest

from conftest import BAGS
from phev_core.quasi_static import fit_quasi_static_model
from phev_core.trip import trip_segment
from phev_core.trip_bag import read_trip_bag
from phev_core.vehicle import default_vehicle_path, load_vehicle
from phev_ecms.controller import EcmsController
from phev_ecms.ecms import ECMS
from phev_ecms.equivalence import CDCSLaw
from phev_plant_sim.model_check import model_along_plant
from phev_plant_sim.plant import PlantConfig


@pytest.mark.parametrize('route, trip', [('hilly_cd', 'trip_024'), ('expressway_ab', 'trip_029')])
def test_the_model_predicts_the_plants_fuel_and_charge_along_its_trajectory(route, trip):
    model = fit_quasi_static_model(load_vehicle(default_vehicle_path()))
    segment = trip_segment(read_trip_bag(BAGS / route / trip), 900.0)
    # start near x_f so that the ECMS (CDCS law) runs the engine and the motor both ways
    controller = EcmsController(ECMS(model), CDCSLaw(0.30, -4.6, 600.0, 0.3))
    agreement = model_along_plant(model, segment, controller, PlantConfig(initial_soc=0.31))
    assert agreement.plant_fuel_kg > 0.05 and agreement.plant_ah_throughput > 1.0     # both sources used
    assert abs(agreement.fuel_error) <= 0.03
    assert abs(agreement.charge_error) <= 0.02

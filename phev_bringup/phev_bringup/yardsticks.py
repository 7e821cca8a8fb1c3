"""The hindsight bound as the comparison computes it, and its replay in the plant.

The bound (phev_planner.hindsight, the DP of Sec. 3.2 on the trip as driven, costed with
the plant's physics) is computed on the plant's own gear schedule
(phev_plant_sim.replay.gear_schedule): no controller in the plant chooses its gear, so a
bound on free gears claims a saving none can reach. Its decisions are then driven through
the plant at 100 Hz (phev_plant_sim.replay): a bound that holds and is tight sits just
below its own replay.
"""

import time
from dataclasses import asdict

from phev_plant_sim.plant import PlantConfig


def plant_bound(model, trip, initial_soc, final_soc, config=None):
    """The hindsight bound of ``trip`` on the plant's gear schedule (``config`` the plant's,
    default PlantConfig at ``initial_soc``)."""
    from phev_plant_sim.replay import gear_schedule
    from phev_planner.hindsight import hindsight_bound

    config = config or PlantConfig(initial_soc=initial_soc)
    return hindsight_bound(model, trip, initial_soc, final_soc, gear_schedule=gear_schedule(model.vehicle, trip, config))


def replay_bound(vehicle, trip, bound, config):
    """The bound's decisions driven through the plant at 100 Hz (phev_plant_sim.replay):
    the figures of a run and its energy ledger, as a dict (the bound_replay JSON)."""
    from phev_plant_sim.plant import simulate
    from phev_plant_sim.replay import ReplayController

    started = time.perf_counter()
    controller = ReplayController(vehicle, bound.engine_on, bound.engine_torque, bound.inverter_idle, bound.stage_s)
    result = simulate(vehicle, trip, controller, config)
    return {'trip': bound.trip, 'fuel_kg': result.fuel_kg, 'final_soc': result.final_soc,
            'final_soc_target': bound.final_soc_target, 'ah_throughput': result.ah_throughput,
            'mean_c_rate': result.mean_c_rate, 'engine_starts': result.engine_starts, 'cost_eur': result.cost_eur,
            'speed_rms_kmh': result.speed_rms_error_mps * 3.6, 'shortfall_steps': result.shortfall_steps,
            'bound_fuel_kg': bound.fuel_kg, 'bound_final_soc': bound.final_soc, 'gears': bound.gears,
            'seconds': time.perf_counter() - started, 'energy': asdict(result.energy)}



"""The hindsight bound: the DP of Sec. 3.2 on a validation trip exactly as it was driven.

A precomputed strategy plans on a route model fitted to earlier trips; the bound is what
perfect knowledge of this trip would allow in the plant: the DP's stages are costed with
the plant's own physics (phev_planner.plant_physics, which also lists the freedoms the
bound has that a causal controller lacks), not with the planning model. Stages are
the trip's own seconds (standstill kept: a stop costs the aux drain and, with the engine
on, idle fuel), speed and acceleration from the logged speed, grade from the same GPS
altitude profile the plant replays (phev_core.road). Demands beyond the powertrain are
clipped to it, as the plant's car falls behind there. Every strategy's saving against
CDCS is read as a share of the bound's saving. The comparison computes it on the plant's
gear schedule and replays its per-stage decisions (kept in HindsightBound) in the plant
(phev_comparison.yardsticks), which shows the bound reachable.
"""

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from phev_core.errors import InputError
from phev_core.road import GradeProfile
from phev_planner.dp import DPProblem


@dataclass(frozen=True)
class DrivenRoute:
    """A trip as DP stages of ``step_s`` seconds (duck-types the RouteModel properties
    that ``segment_inputs`` reads)."""

    route_id: str
    boundaries_m: np.ndarray      # N+1
    speed: np.ndarray             # N, mean over the stage
    acceleration: np.ndarray      # N
    grade: np.ndarray             # N, rad
    travel_time: np.ndarray       # N, s

    @property
    def segments(self):
        return len(self.speed)


def driven_route(trip, step_s=1.0):
    times = np.arange(0.0, trip.duration_s + 1e-9, step_s)
    speed = np.interp(times, trip.time_s, trip.speed_mps)
    mean = 0.5 * (speed[1:] + speed[:-1])
    boundaries = np.concatenate(([0.0], np.cumsum(mean * step_s)))
    road = GradeProfile(trip)
    grade = np.array([road.at(0.5 * (a + b)) for a, b in zip(boundaries[:-1], boundaries[1:])])
    return DrivenRoute(trip.name, boundaries, mean, np.diff(speed) / step_s, grade, np.full(len(mean), step_s))


@dataclass(frozen=True)
class HindsightBound:
    trip: str
    fuel_kg: float                # including restart fuel
    final_soc: float
    final_soc_target: float
    ah_throughput: float
    mean_c_rate: float            # 1/h
    engine_starts: int
    cost_eur: float
    solve_time_s: float
    stages: int
    position_km: list
    soc: list
    # the decisions per stage of stage_s, for the replay in the plant (phev_plant_sim.replay)
    stage_s: float = 1.0
    gears: str = 'free'           # 'plant schedule': the engine ran in the plant's gear of each stage
    engine_on: list = None
    engine_torque: list = None    # N m
    inverter_idle: list = None

    def save(self, path):
        Path(path).write_text(json.dumps(asdict(self)))

    @classmethod
    def load(cls, path):
        try:
            return cls(**json.loads(Path(path).read_text()))
        except (OSError, ValueError, TypeError) as error:
            raise InputError(path, 'hindsight bound', str(path),
                             f"not a bound file ({type(error).__name__}: {error})") \
                from None


# SoC grid step of the bound. With 1 s stages a stage moves the SoC by 1e-4..1e-3, and
# linear interpolation of the (convex) cost-to-go between grid points taxes every move by
# up to J'' dx^2 / 8: on the planner's 400-point grid (dx = 1.7e-3) that tax made the DP
# keep charge it should use. The grid spans x_f - 0.02 .. x_0 + 0.05 only.
BOUND_SOC_STEP = 1e-4
# The bound's SoC trajectory is kept every this many seconds of the trip (HindsightBound.soc).
TRAJECTORY_EVERY_S = 10.0


def hindsight_bound(model, trip, initial_soc, final_soc, soc_step=BOUND_SOC_STEP, step_s=1.0, physics='plant',
                    shortcuts=True, gear_schedule=None):
    """The DP on ``trip`` as driven; its Ah throughput from the cell currents of the optimal
    controls along the exact SoC trajectory. ``physics``: 'plant' (the bound) or 'model'
    (the same DP on the planning model, which is no bound: kept for comparison);
    ``gear_schedule``: the plant's gear per stage (phev_plant_sim.replay.gear_schedule),
    the only gear the engine may run in; None: any gear (a freedom no controller in the
    plant has);
    ``shortcuts``: only the states that can still reach x_f, and no control another beats
    in both fuel and battery power (phev_planner.dp; the same result, tested)."""
    from phev_planner.dp import ModelPhysics
    from phev_planner.plant_physics import PlantPhysics
    from phev_planner.segments import segment_inputs

    v = model.vehicle
    route = driven_route(trip, step_s)
    start = time.perf_counter()
    if physics not in ('plant', 'model'):
        raise ValueError(f"physics = {physics!r}: expected 'plant' or 'model'")
    if gear_schedule is not None and physics != 'plant':
        raise ValueError("a gear schedule restricts the plant's physics only")
    stage_physics = PlantPhysics(v, gear_schedule) if physics == 'plant' else ModelPhysics(model)
    low, high = max(v.soc_min, min(final_soc, initial_soc) - 0.02), min(v.soc_max, max(final_soc, initial_soc) + 0.05)
    problem = DPProblem(model, route, initial_soc, final_soc, soc_points=int((high - low) / soc_step) + 1,
                        margin=0.0, soc_range=(low, high), inputs=segment_inputs(route, model, tolerance=np.inf),
                        physics=stage_physics, reachable_band=shortcuts, prune_dominated=shortcuts)
    solution = problem.solve(store=False)
    elapsed = time.perf_counter() - start
    current = problem.physics.cell_current(solution.battery_power, solution.soc[:-1])
    ah = float(np.sum(np.abs(current) * problem.inputs.time) / 3600.0)
    duration = float(np.sum(problem.inputs.time))
    capacity_ah = model.vehicle.capacity_ah
    keep = slice(None, None, max(1, int(round(TRAJECTORY_EVERY_S / step_s))))
    return HindsightBound(
        trip=trip.name, fuel_kg=solution.fuel_kg, final_soc=float(solution.soc[-1]), final_soc_target=final_soc,
        ah_throughput=ah, mean_c_rate=ah / capacity_ah / (duration / 3600.0), engine_starts=solution.engine_starts,
        cost_eur=solution.forward_cost_eur, solve_time_s=elapsed, stages=problem.inputs.count,
        position_km=(route.boundaries_m[keep] / 1000.0).tolist(), soc=solution.soc[keep].tolist(), stage_s=step_s,
        gears='free' if gear_schedule is None else 'plant schedule',
        engine_on=[int(on) for on in solution.engine_on], engine_torque=solution.engine_torque.round(4).tolist(),
        inverter_idle=[int(idle) for idle in solution.inverter_idle])

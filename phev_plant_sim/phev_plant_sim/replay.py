"""A decision sequence replayed in the plant at 100 Hz: what makes the hindsight bound a
yardstick that holds and is tight (the bound of phev_planner.hindsight, its decisions
driven forward through the plant's driver, gearbox, torque lag and limits).

The bound decides per stage of ``stage_s`` seconds: engine on or off, the engine torque,
and whether the inverter idles (a zero torque command: the motor's spin loss drags the
shaft, no battery draw). The replay is feed-forward, with no feedback on SoC or fuel:

- engine off: the motor meets the driver's demand of this step (the brakes what regen
  cannot), or, where the stage idles the inverter, a zero torque command;
- engine on: the stage's engine torque, commanded ``lead_s`` ahead (the engine follows
  its reference with a first-order lag, so a torque step is sent one lag early), the
  motor taking the rest of this step's demand in the plant's own gear; where the stage
  idles the inverter, the engine alone meets the demand and the spin drag.

What the replay cannot follow is the gap between the bound and the plant: the demand
within a stage (the bound costs the stage's mean), the driver's speed error, the torque
lag, and the gear where the plant's shift schedule differs from the bound's. The bound
is therefore computed on the plant's own gear schedule (``gear_schedule``, the gear the
plant's shift logic selects on this trip, per stage), not on free gears.
"""

import numpy as np

from phev_core.components import Battery, Engine, Motor
from phev_core.compiled import CONTROLLER_SIGNATURE, compiled_with
from phev_plant_sim import plant_core as core
from phev_plant_sim.plant import Plant, PlantConfig, simulate
from phev_plant_sim.rule_controller import RuleController


def gear_schedule(vehicle, trip, config=PlantConfig(), stage_s=1.0):
    """The plant's gear per stage of ``stage_s`` on ``trip``: the gear held for most of the
    stage's 100 Hz steps when the rule controller drives (the shift schedule follows the
    speed; a kick-down needs a demand beyond engine and motor together, which no
    controller in the plant can avoid)."""
    plant = Plant(vehicle, trip, config)
    result = simulate(vehicle, trip, RuleController(vehicle), config, trace_every=1)
    gears = np.asarray(result.trace['gear'], dtype=np.int64)
    per_stage = int(round(stage_s / config.dt))
    stages = int(np.floor(trip.duration_s / stage_s + 1e-9))
    schedule = np.empty(stages, dtype=np.int64)
    for s in range(stages):
        held = gears[s * per_stage:min((s + 1) * per_stage, plant.steps)]
        schedule[s] = np.bincount(held).argmax() if held.size else gears[-1]
    return schedule


@compiled_with(CONTROLLER_SIGNATURE)
def replay_command(state, data, law_state, law_data, time_s, position, latitude, longitude, demand, motor_speed, gear,
                   soc):
    """The command of the stage in force at ``time_s`` (module docstring); the decision
    arrays follow the plant's data at the offset in its last slot."""
    base = int(data[data.size - 1])
    n, stage_s, lead_s = int(data[base]), data[base + 1], data[base + 2]
    engine_on_at, torque_at, idle_at = base + 3, base + 3 + n, base + 3 + 2 * n
    stage = min(int(time_s / stage_s), n - 1)
    ahead = min(int((time_s + lead_s) / stage_s), n - 1)
    eta_f = data[core.P_FINAL_EFFICIENCY] if demand >= 0.0 else 1.0 / data[core.P_FINAL_EFFICIENCY]
    shaft = demand / (eta_f * data[core.P_FINAL_RATIO])
    t_min = core.motor_min_torque(data, motor_speed)
    if data[engine_on_at + stage] == 0.0:
        if data[idle_at + stage] != 0.0:
            return False, 0.0, 0.0
        return False, 0.0, max(shaft, t_min)
    ratio = data[core.P_GEAR_RATIO + gear - 1]
    gain = data[core.P_GEAR_EFFICIENCY + gear - 1] * ratio
    clutch_closed = motor_speed * ratio >= data[core.P_IDLE_SPEED] or gear == 1
    if data[idle_at + stage] != 0.0 and clutch_closed:
        return True, max((shaft + core.spin_drag_torque(data, motor_speed)) / gain, 0.0), 0.0
    torque = data[torque_at + ahead] if data[engine_on_at + ahead] != 0.0 else data[torque_at + stage]
    motor = shaft - gain * torque if clutch_closed else shaft
    if demand < 0.0:
        motor = max(motor, t_min)
    return True, torque, motor


class ReplayController:
    """The plant-side controller of a decision sequence (``replay_command``); per stage
    ``engine_on``, ``engine_torque`` (N m) and ``inverter_idle``."""

    def __init__(self, vehicle, engine_on, engine_torque, inverter_idle, stage_s=1.0, lead_s=None):
        engine = Engine(vehicle, vehicle.engine_idle_speed, vehicle.engine_torque_lag)
        motor = Motor(vehicle, vehicle.motor_max_speed)
        lead_s = vehicle.engine_torque_lag if lead_s is None else lead_s
        n = len(engine_on)
        if not n == len(engine_torque) == len(inverter_idle) or n == 0:
            raise ValueError(f"{n} engine states, {len(engine_torque)} engine torques and {len(inverter_idle)} "
                             "inverter states: give one of each per stage, at least one stage")
        data = core.plant_data(vehicle, PlantConfig(), engine, motor, Battery(vehicle))
        decisions = np.concatenate(([n, stage_s, lead_s], np.asarray(engine_on, float),
                                    np.asarray(engine_torque, float), np.asarray(inverter_idle, float)))
        self.data = np.concatenate((data, decisions, [float(data.size)]))
        self.unused = np.zeros(0)

    def compiled(self):
        return replay_command, self.unused, self.data, self.unused, self.unused

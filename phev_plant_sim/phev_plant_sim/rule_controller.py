"""A simple rule-based controller for exercising the plant (not one of the paper's
strategies): drive electrically while the SoC is above ``charge_sustain_soc`` and the
motor can meet the demand; otherwise run the engine in the current gear to meet the
demand (plus ``charge_torque`` at the engine when sustaining), the motor taking the
rest; regenerate when braking. It uses the plant's true limits and never asks for
more than they allow, so it is a clean reference for tests and benchmarks.

Compiled (``rule_command``, phev_core.compiled.CONTROLLER_SIGNATURE) on the plant's
data array, with its two settings appended at the end.
"""

import numpy as np

from phev_core.command import Command
from phev_core.compiled import CONTROLLER_SIGNATURE, compiled_with
from phev_core.components import Battery, Engine, Motor
from phev_plant_sim import plant_core as core
from phev_plant_sim.plant import PlantConfig


@compiled_with(CONTROLLER_SIGNATURE)
def rule_command(state, data, law_state, law_data, time_s, position, latitude, longitude, demand, motor_speed, gear,
                 soc):
    charge_sustain_soc, charge_torque = data[data.size - 2], data[data.size - 1]
    eta_f = data[core.P_FINAL_EFFICIENCY] if demand >= 0.0 else 1.0 / data[core.P_FINAL_EFFICIENCY]
    shaft = demand / (eta_f * data[core.P_FINAL_RATIO])
    t_min, t_max = core.motor_min_torque(data, motor_speed), core.motor_max_torque(data, motor_speed)
    if demand < 0.0:
        return False, 0.0, max(shaft, t_min)
    gear_ratio = data[core.P_GEAR_RATIO + gear - 1]
    ratio = gear_ratio * data[core.P_GEAR_EFFICIENCY + gear - 1]
    engine_speed = motor_speed * gear_ratio
    engine_usable = engine_speed >= data[core.P_IDLE_SPEED]
    sustaining = soc <= charge_sustain_soc
    if engine_usable and (sustaining or shaft > t_max):
        extra = charge_torque if sustaining else 0.0
        engine_torque = min(max(shaft / ratio + extra, 0.0), core.engine_max_torque(data, engine_speed))
        motor_torque = min(max(shaft - ratio * engine_torque, t_min), t_max)
        return True, engine_torque, motor_torque
    return False, 0.0, min(shaft, t_max)


class RuleController:
    def __init__(self, vehicle, charge_sustain_soc=0.3, charge_torque=20.0):
        engine = Engine(vehicle, vehicle.engine_idle_speed, vehicle.engine_torque_lag)
        motor = Motor(vehicle, vehicle.motor_max_speed)
        self.charge_sustain_soc, self.charge_torque = charge_sustain_soc, charge_torque
        self.data = np.append(core.plant_data(vehicle, PlantConfig(), engine, motor, Battery(vehicle)),
                              [charge_sustain_soc, charge_torque])
        self.unused = np.zeros(0)

    def __call__(self, state):
        return Command(*rule_command(self.unused, self.data, self.unused, self.unused, 0.0,
                                     float(state.position_m), float(state.latitude_deg), float(state.longitude_deg),
                                     float(state.wheel_torque_demand_nm),
                                     float(state.motor_speed_radps), int(state.gear), float(state.soc)))

    def compiled(self):
        return rule_command, self.unused, self.data, self.unused, self.unused

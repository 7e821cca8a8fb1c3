"""A simple rule-based controller for exercising the plant (not one of the paper's
strategies): drive electrically while the SoC is above ``charge_sustain_soc`` and the
motor can meet the demand; otherwise run the engine in the current gear to meet the
demand (plus ``charge_torque`` at the engine when sustaining), the motor taking the
rest; regenerate when braking. It uses the plant's true limits and never asks for
more than they allow, so it is a clean reference for tests and benchmarks.
"""

from phev_core.components import Engine, Motor
from phev_core.command import Command


class RuleController:
    def __init__(self, vehicle, charge_sustain_soc=0.3, charge_torque=20.0):
        self.engine = Engine(vehicle, vehicle.engine_idle_speed, vehicle.engine_torque_lag)
        self.motor = Motor(vehicle, vehicle.motor_max_speed)
        self.final_drive_ratio = vehicle.final_drive_ratio
        self.final_drive_efficiency = vehicle.final_drive_efficiency
        self.gear_ratios, self.gear_efficiencies = vehicle.gear_ratios, vehicle.gear_efficiencies
        self.charge_sustain_soc, self.charge_torque = charge_sustain_soc, charge_torque

    def __call__(self, state):
        demand = state.wheel_torque_demand_nm
        eta_f = self.final_drive_efficiency if demand >= 0.0 else 1.0 / self.final_drive_efficiency
        shaft = demand / (eta_f * self.final_drive_ratio)
        w_em = state.motor_speed_radps
        t_min, t_max = self.motor.min_torque(w_em), self.motor.max_torque(w_em)
        if demand < 0.0:
            return Command(False, 0.0, max(shaft, t_min))
        ratio = self.gear_ratios[state.gear - 1] * self.gear_efficiencies[state.gear - 1]
        w_ice = w_em * self.gear_ratios[state.gear - 1]
        engine_usable = w_ice >= self.engine.idle_speed
        sustaining = state.soc <= self.charge_sustain_soc
        if engine_usable and (sustaining or shaft > t_max):
            extra = self.charge_torque if sustaining else 0.0
            engine_torque = min(max(shaft / ratio + extra, 0.0), self.engine.max_torque(w_ice))
            motor_torque = min(max(shaft - ratio * engine_torque, t_min), t_max)
            return Command(True, engine_torque, motor_torque)
        return Command(False, 0.0, min(shaft, t_max))

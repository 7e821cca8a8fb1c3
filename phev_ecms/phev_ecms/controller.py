"""The on-line controller as a plain callable: equivalence-factor law + ECMS split.

``EcmsController(ecms, law)(state) -> Command`` works on any object with the PlantState
field names (the plant library's snapshot or a phev_msgs/PlantState), so the same code
runs in the library closed loop and in the ECMS node.
"""

from phev_core.command import Command


class EcmsController:
    def __init__(self, ecms, law):
        self.ecms, self.law = ecms, law
        self.last_lambda = 0.0

    def __call__(self, state, time_s=None):
        t = state.time_s if time_s is None else time_s
        lam = self.law(t, state.position_m, state.soc)
        self.last_lambda = lam
        on, engine, motor = self.ecms.step(t, state.wheel_torque_demand_nm, state.motor_speed_radps,
                                           state.gear, state.soc, lam)
        return Command(on, engine, motor)

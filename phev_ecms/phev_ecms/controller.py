"""The on-line controller as a plain callable: equivalence-factor law + ECMS split.

``EcmsController(ecms, law)(state) -> Command`` works on any object with the PlantState
field names (the plant library's snapshot or a phev_msgs/PlantState), so the same code
runs in the library closed loop and in the ECMS node. Law and split are one compiled
call (``ecms_core.ecms_controller``); ``compiled()`` hands the same function and arrays
to the plant's compiled loop.
"""

from phev_core.command import Command
from phev_ecms import ecms_core


class EcmsController:
    def __init__(self, ecms, law):
        self.ecms, self.law = ecms, law
        self.gears = len(ecms.gear_ratios)

    @property
    def last_lambda(self):
        return float(self.ecms.state[ecms_core.E_LAST_LAMBDA])

    def __call__(self, state, time_s=None):
        t = state.time_s if time_s is None else time_s
        gear = int(state.gear)
        if not 1 <= gear <= self.gears:
            raise ValueError(f"gear {gear} outside 1..{self.gears}")
        on, engine, motor = ecms_core.ecms_controller(
            self.ecms.state, self.ecms.data, self.law.law_state, self.law.law_data, float(t), float(state.position_m),
            float(state.latitude_deg), float(state.longitude_deg), float(state.wheel_torque_demand_nm),
            float(state.motor_speed_radps), gear, float(state.soc))
        return Command(on, engine, motor)

    def reset(self):
        """The ECMS and the law back to a new trip's state."""
        self.ecms.reset()
        self.law.reset()

    def compiled(self):
        """(kernel, state, data, law state, law data) for the plant's compiled loop."""
        return ecms_core.ecms_controller, self.ecms.state, self.ecms.data, self.law.law_state, self.law.law_data

"""The powertrain command: what a controller (the ECMS, a rule controller) asks of the
plant for one step, as the plant library and the nodes exchange it (the plain-Python
form of phev_msgs/PowertrainCommand)."""

from dataclasses import dataclass


@dataclass(frozen=True)
class Command:
    engine_on: bool
    engine_torque_nm: float
    motor_torque_nm: float


def command_from_msg(msg):
    """A Command from a phev_msgs/PowertrainCommand (rclpy or rosbags)."""
    return Command(bool(msg.engine_on), msg.engine_torque_reference_nm, msg.motor_torque_reference_nm)

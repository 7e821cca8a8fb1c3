# Torque references from the energy-management controller, answering one PlantState.
# SI units; the equivalence factor is in EUR per unit SoC (negative: charge is worth money).

# Stamp copied from the PlantState this command answers.
std_msgs/Header header
# Step index k of the PlantState this command answers.
uint64 step

bool engine_on
float64 engine_torque_reference_nm
float64 motor_torque_reference_nm

# Equivalence factor lambda actually used in Eq. 19 for this step [EUR per unit SoC].
float64 equivalence_factor

uint8 STRATEGY_SOC_REFERENCE = 0   # lambda from a PI on a SoC reference (Eqs. 20-21)
uint8 STRATEGY_COST_TO_GO = 1      # lambda = dJ/dx from a DP cost-to-go (Eq. 22)
uint8 STRATEGY_CDCS = 2            # charge depleting, charge sustaining (Eq. 23)
uint8 STRATEGY_COST_TO_GO_PI = 3   # dJ/dx plus a PI on the DP's own optimal SoC trajectory
uint8 STRATEGY_SOC_REFERENCE_CALIBRATED = 4  # SoC reference, calibrated price and landing gain
uint8 STRATEGY_COST_TO_GO_CALIBRATED = 5     # dJ/dx, calibrated price, landing pull to the DP trajectory
# Strategy that produced this command (after any fallback).
uint8 strategy

# True when the controller could not use its configured strategy or input
# (no or invalid plan, invalid state) and answered with a fallback; reason says why.
bool fallback
string fallback_reason

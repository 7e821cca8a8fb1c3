"""The charge balance of a strategy comparison, one definition for the commute report
(phev_comparison.report) and the fleet evaluation (phev_fleet.evaluation): fuel corrected to
the final SoC target with the detailed plan's marginal cost of charge, turned into fuel
at the fuel price (a deficit costs the fuel that recharges it, a surplus is credited),
and a run that ends more than SOC_TARGET_TOLERANCE below the target counts as a miss.
"""

from phev_core.quasi_static import FUEL_PRICE_EUR_PER_KG

SOC_TARGET_TOLERANCE = 0.005


def kg_per_unit_soc(lambda0):
    """Fuel per unit SoC of a plan's lambda0 (EUR per unit SoC) at the fuel price."""
    return abs(lambda0) / FUEL_PRICE_EUR_PER_KG


def fuel_at_target(fuel_kg, final_soc, target_soc, kg_per_soc):
    """fuel + (x_f - x_end) |lambda0| / fuel price."""
    return fuel_kg + (target_soc - final_soc) * kg_per_soc


def misses_target(final_soc, target_soc):
    return final_soc < target_soc - SOC_TARGET_TOLERANCE

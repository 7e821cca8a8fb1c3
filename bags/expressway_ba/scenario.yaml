# Scenario of route expressway_ba (real MOTIVES-LAB trips; see bags/README.md for provenance).
route_id: expressway_ba
description: "Changchun expressway, B -> A (the way back), 23-25 km"
synthetic: false
# Training trips build the route model and plans; validation trips are driven by the plant.
# Split: the lowest-numbered trips train, the rest validate (fixed, so runs are comparable).
training: [trip_030]
validation: [trip_065]
# SoC window: see bags/README.md "Initial SoC". Final SoC as in the paper (Table 1).
initial_soc: 0.55
final_soc: 0.30

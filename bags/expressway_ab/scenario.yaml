# Scenario of route expressway_ab (real MOTIVES-LAB trips; see bags/README.md for provenance).
route_id: expressway_ab
description: "Changchun expressway, A -> B, 26 km, top speeds 118-125 km/h"
synthetic: false
# Training trips build the route model and plans; validation trips are driven by the plant.
# Split: the lowest-numbered trips train, the rest validate (fixed, so runs are comparable).
training: [trip_026, trip_027, trip_028]
validation: [trip_029, trip_064]
# SoC window: see bags/README.md "Initial SoC". Final SoC as in the paper (Table 1).
initial_soc: 0.55
final_soc: 0.30

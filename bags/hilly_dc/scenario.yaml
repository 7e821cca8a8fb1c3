# Scenario of route hilly_dc (real MOTIVES-LAB trips; see bags/README.md for provenance).
route_id: hilly_dc
description: "Changchun hilly suburban road, D -> C (the way back), 15 km; trip_101 takes a 19 km detour and only validates"
synthetic: false
# Training trips build the route model and plans; validation trips are driven by the plant.
# Split: the lowest-numbered trips train, the rest validate (fixed, so runs are comparable).
training: [trip_025, trip_099]
validation: [trip_100, trip_101]
# SoC window: see bags/README.md "Initial SoC". Final SoC as in the paper (Table 1).
initial_soc: 0.40
final_soc: 0.30

# Scenario of route hilly_cd (real MOTIVES-LAB trips; see bags/README.md for provenance).
route_id: hilly_cd
description: "Changchun hilly suburban road, C -> D, 14 km, altitude 211-270 m, 3-11 stops"
synthetic: false
# Training trips build the route model and plans; validation trips are driven by the plant.
# Split: the lowest-numbered trips train, the rest validate (fixed, so runs are comparable).
training: [trip_021, trip_022, trip_023]
validation: [trip_024, trip_059]
# SoC window: see bags/README.md "Initial SoC". Final SoC as in the paper (Table 1).
initial_soc: 0.40
final_soc: 0.30

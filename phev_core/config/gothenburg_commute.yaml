# A commute into Gothenburg at the paper's scale, for SYNTHETIC trips (phev_core synth_trips).
# Modelled loosely on Alingsås -> Göteborg: local streets in Alingsås, the rural road to the
# E20, the E20 motorway down the Säveån valley past Lerum and Partille, and city streets to
# central Göteborg. Lengths, limits and altitudes are approximate (from general knowledge of
# the area, not surveyed): do not take them for the real road. Swedish limits: urban 40/50,
# rural 70/80, motorway 100/110/120 km/h. Altitudes are metres above sea level at the END
# of each section (the route starts at 'start_altitude_m'); features are at positions (m)
# from the section's start.
name: gothenburg_commute
description: "Alingsås -> Göteborg commute (approximate, synthetic), 48 km: urban, rural, E20 motorway, city"
start_altitude_m: 62
waypoints:            # polyline for the GPS positions (lat, lon), approximate
  - [57.9300, 12.5330]
  - [57.9180, 12.4800]
  - [57.8880, 12.3800]
  - [57.8240, 12.2700]
  - [57.7760, 12.1400]
  - [57.7350, 12.0500]
  - [57.7160, 11.9900]
  - [57.7080, 11.9740]
sections:
  - {length_m: 1200, road: urban, limit_kmh: 40, altitude_m: 58, lights: [450, 1100]}
  - {length_m: 2300, road: urban, limit_kmh: 50, altitude_m: 66, lights: [900, 2100], roundabouts: [1500]}
  - {length_m: 3500, road: rural, limit_kmh: 70, altitude_m: 88, junctions: [1800], roundabouts: [3400]}
  - {length_m: 5000, road: rural, limit_kmh: 80, altitude_m: 74, junctions: [2500]}
  - {length_m: 9000, road: motorway, limit_kmh: 110, altitude_m: 45}
  - {length_m: 8000, road: motorway, limit_kmh: 120, altitude_m: 20}
  - {length_m: 7000, road: motorway, limit_kmh: 110, altitude_m: 35}
  - {length_m: 5000, road: motorway, limit_kmh: 100, altitude_m: 12}
  - {length_m: 2500, road: urban, limit_kmh: 70, altitude_m: 10, roundabouts: [1200], lights: [2300]}
  - {length_m: 2800, road: urban, limit_kmh: 50, altitude_m: 14, lights: [600, 1300, 2000, 2700]}
  - {length_m: 1700, road: urban, limit_kmh: 40, altitude_m: 8, lights: [500, 1100], junctions: [1650]}

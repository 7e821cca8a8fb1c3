# The trip the plant replays, latched (transient local) on /phev/plant/trip before its
# first state: what a controller checks its plan against (a plan of another route is
# refused by the ECMS).

std_msgs/Header header
string trip_name
# Route of the trip ('' = unknown): the plant's route_id parameter, else the route_id of
# the scenario.yaml in the trip bag's folder when that scenario lists the trip.
string route_id
float64 length_m                 # distance of the trip as replayed (a segment: its own)
float64 duration_s
string source                    # the trip bag it was read from

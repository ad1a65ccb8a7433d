"""Perception (paper III-B): robot-side processing of the 3D LiDAR.

- :mod:`fprepro.perception.occupancy` -- egocentric 3D log-odds map, shifting, flattening (III-B.1).
- :mod:`fprepro.perception.waypoints` -- waypoint subgraph from the GVD of the flattened map (III-B.1).
- :mod:`fprepro.perception.boundary` -- outer boundary and raw slice scans (III-B.2).
- :mod:`fprepro.perception.pipeline` -- the per-frame perception step.

Nothing here knows the floorplan's scale: inputs are observations and the robot's own geometry.
"""

"""Navigation (paper III-E): global planners on the hierarchical graph and on grids, and the MPPI local planner."""

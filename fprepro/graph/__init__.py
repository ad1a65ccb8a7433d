"""Graph Builder (paper III-D): the hierarchical floorplan + waypoint graph and its augmentation."""

"""Path planning around the scenario's static obstacles: occupancy grid (grid) and A* (astar)."""

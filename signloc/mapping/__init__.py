"""Map building: graphs from public maps (floor plans, OpenStreetMap) and their tools."""

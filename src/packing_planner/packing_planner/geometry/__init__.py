"""Pure heightmap geometry: orientations, object and box heightmaps, bottom levels, landing heights."""

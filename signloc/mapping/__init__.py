"""Map building: registration of floor plans to OSM footprints, stitching, venue manifests."""

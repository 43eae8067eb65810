"""The world's geometry: obstacle models and the exact python-fcl check (`world`), the
distance fields the factors read (`distance_field`, `grid_field` and their compiled kernels)
and the perceived models' data (`perceived`). Root frame, metres."""

"""A studio's own rig as a usdbody template: surface maps between topologies, carried-over landmarks and joints."""

from .surface import SurfaceMap, closest_points, triangulate

__all__ = ["SurfaceMap", "closest_points", "triangulate"]

"""bladeseg: DEM simulation of granular size segregation driven by a moving subsurface blade."""
__version__ = "0.1.0"

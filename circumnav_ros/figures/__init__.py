"""
Every figure the package draws (matplotlib): the paper's four panels, a fleet's panels.

``panels`` draws them from arrays; the tools (``circumnav sim``, ``circumnav plot``, the
preflight, ``make demo``) call it with what they simulated, replayed or recorded.
"""
from circumnav_ros.figures.maps import outcome_maps
from circumnav_ros.figures.panels import fleet_panels, four_panels, image_format

__all__ = ['fleet_panels', 'four_panels', 'image_format', 'outcome_maps']

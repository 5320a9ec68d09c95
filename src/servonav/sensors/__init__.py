"""Sensor-model plug-ins of the SNA planner (:class:`servonav.planning.interfaces.SensorModel`).

* :mod:`.plane_camera`: PNS — a perspective camera over a planar textured scene (photometric features);
* :mod:`.altimeter`: a downward range-profile (gimballed altimeter array) over a height map.
"""

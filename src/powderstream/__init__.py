"""powderstream: four-way coupled DEM-CFD simulation of the DED powder stream.

Pipeline (DESIGN section 1): ``case`` -> ``nozzle`` / ``powder`` (injection) ->
``dem``, ``cfd``, ``coupling`` -> ``simulation`` -> ``outputs`` / ``post``; ``bc`` turns
two-camera particle-trace images into the outlet boundary condition; ``backends`` runs the
same case on other engines.
"""

__version__ = "0.1.0"

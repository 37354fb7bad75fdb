"""Dexterous mobility (thesis Chapter 6): posture-annotated maps, lattice A*, ...

* :mod:`.world` -- annotated occupancy grids, per-posture obstacle maps, the file format,
* :mod:`.scenarios` -- the three scenarios of Fig. 6.2,
* :mod:`.lattice` -- the state lattice and its motion primitives (Sec. 6.2.3.1),
* :mod:`.heuristic` -- the Dijkstra look-up-table heuristic (Sec. 6.2.3.2),
* :mod:`.astar` -- lattice A* with a compiled (numba) core.
"""

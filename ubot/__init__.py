"""ubot: Drake models, controllers and belief-space planners for uBot-6 and uBot-7.

A reconstruction of the system in D. Ruiken, *Belief-Space Planning for Resourceful
Manipulation and Mobility*, PhD thesis, UMass Amherst, 2017.
"""

__version__ = "0.1.0"

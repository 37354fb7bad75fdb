"""uBot-6 and uBot-7 as Drake ``MultibodyPlant``s (thesis Chapter 3).

* :mod:`.specs` -- Tables 3.1 and 3.2, the single source of truth,
* :mod:`.layout` -- derived link lengths and mass split,
* :mod:`.generate` / :mod:`.description` -- the generated SDFormat / URDF model,
* :mod:`.build` -- parsing into a plant, floor, PD gains,
* :mod:`.postures` -- named postural configurations (Sec. 3.2),
* :mod:`.sensors` -- IMU, encoders, SEA torques, wrist wrenches,
* :mod:`.measure` -- kinematic measurements (dimensions, floor clearances).
"""

from .build import AddGround, AddUbot, UbotModel, make_plant, plant_config, set_pd_gains
from .specs import SpecError, get_spec

__all__ = ["AddGround", "AddUbot", "UbotModel", "make_plant", "plant_config", "set_pd_gains",
           "SpecError", "get_spec"]

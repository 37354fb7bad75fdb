import os

os.environ.setdefault("MPLBACKEND", "Agg")

import pytest  # noqa: E402

from ubot.diagrams.station import MakeUbotStation, RobotConfig, StationConfig  # noqa: E402
from ubot.plant.build import make_plant  # noqa: E402


@pytest.fixture(scope="session", params=["ubot6", "ubot7"])
def variant(request):
    return request.param


@pytest.fixture(scope="session")
def plant_bundle(variant):
    """(plant, scene_graph, model) for one variant, finalized."""
    return make_plant(variant)


def station_for(variant, **robot_kwargs):
    return MakeUbotStation(StationConfig(robots=[RobotConfig(variant, **robot_kwargs)]))


@pytest.fixture(scope="session")
def ubot6():
    """(plant, scene_graph, model) of uBot-6, finalized."""
    return make_plant("ubot6")

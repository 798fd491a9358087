"""Every scenario `simulate --scenario` knows, by name: a function of the seed."""
from __future__ import annotations

from typing import Callable

from .crowd import crowd
from .deployments import corridor, platform, sparse
from .simulation import Scenario, car, hallway, hallway_tilted, hallway_two_cameras, \
    hallway_two_people
from .tram import tram_stop

SCENARIOS: dict[str, Callable[[int], Scenario]] = {
    "hallway_away": lambda seed: hallway("away", seed),
    "hallway_towards": lambda seed: hallway("towards", seed),
    "hallway_tilted": hallway_tilted,
    "hallway_two_people": hallway_two_people,
    "hallway_two_cameras": hallway_two_cameras,
    "car": car,
    "crowd": crowd,
    "tram_stop": tram_stop,
    "corridor": corridor,
    "platform": platform,
    "sparse": sparse,
}
DEPLOYMENTS = ("corridor", "platform", "sparse")  # the sites with real-UWB range errors

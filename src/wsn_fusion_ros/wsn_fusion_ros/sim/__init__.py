"""The simulator: seeded scenarios (hallway, car, crowd, tram stop) written to bags, with the identity of every box beside them."""

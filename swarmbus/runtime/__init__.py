"""Running a profile: the Zenoh bus, the host that supervises node processes, the node process itself, the sim
clock and presence on the bus."""

"""The simulated heterogeneous-robot world: team, monitoring and picking worlds, experts, oracle, scenarios."""

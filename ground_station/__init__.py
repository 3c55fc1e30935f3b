"""Everything that talks MAVLink: mission protocol client, simulated vehicle, links, replay, CLI."""

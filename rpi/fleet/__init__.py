"""`adsb-bridge fleet`: many UAVs sharing one simulated 1090 MHz channel, each planning from
what it decodes (issue 14). See docs/fleet.md."""

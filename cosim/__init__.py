"""Co-simulation master, verification and benchmark front ends for terrain-aware bipedal locomotion."""

"""Reduced-order and symbolic models: 3D-ALIP (3.10), impact maps (3.12)/(4.12), periodic orbits (3.21),
slip bounds (3.20), periodic DARE terminal costs (4.9)-(4.11), swing references (3.23), symbolic RABBIT."""

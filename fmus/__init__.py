"""FMU build machinery: generic FMI 2.0 CS layer (``fmi2/``), toolchain, one folder per FMU (see README.md)."""

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")


def pytest_addoption(parser):
    parser.addoption("--full", action="store_true",
                     help="run every verification check at its full length (as `cosim verify --full`)")


def pytest_configure(config):
    # read by cosim.verification.registry.full_runs(); set in the xdist workers too (they configure likewise)
    if config.getoption("--full"):
        os.environ["COSIM_VERIFY_FULL"] = "1"

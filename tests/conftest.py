import pytest

from collidability.geometry import fit_link_ellipsoids
from collidability.robot import Robot


@pytest.fixture(scope="session")
def paper_arm():
    robot = Robot.load("choi_kim_4link")
    robot.model.gravity.linear[:] = 0.0
    return robot


@pytest.fixture(scope="session")
def panda():
    return Robot.load("panda")


@pytest.fixture(scope="session")
def xarm7():
    return Robot.load("xarm7")


@pytest.fixture(scope="session")
def paper_ellipsoids(paper_arm):
    return fit_link_ellipsoids(paper_arm)


@pytest.fixture(scope="session")
def panda_ellipsoids(panda):
    return fit_link_ellipsoids(panda)


@pytest.fixture(scope="session")
def xarm7_ellipsoids(xarm7):
    return fit_link_ellipsoids(xarm7)


def random_q(robot, rng, spread=1.5):
    """A seeded random configuration in [-spread, spread] (continuous joints: random angle)."""
    import pinocchio as pin

    tangent = rng.uniform(-spread, spread, robot.nv)
    return pin.integrate(robot.model, pin.neutral(robot.model), tangent)


def bundled_config_data(stem, **changes):
    """A bundled config's YAML mapping with ``section__key=value`` changes, and the parser that
    validates it (``config_from_dict``)."""
    import yaml

    from collidability.experiment.config import bundled_configs, config_from_dict

    path = next(p for p in bundled_configs() if p.stem == stem)
    data = yaml.safe_load(path.read_text())
    for key, value in changes.items():
        section, name = key.split("__")
        data[section][name] = value
    return data, config_from_dict

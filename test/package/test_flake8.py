"""ament_flake8 over the package (the ROS 2 linter, ROS 2 default configuration)."""
import pytest
from ament_flake8.main import main_with_errors

from conftest import ROOT


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    paths = [ROOT / 'circumnav_ros', ROOT / 'test', ROOT / 'launch', ROOT / 'setup.py']
    rc, errors = main_with_errors(argv=[str(p) for p in paths if p.exists()])
    assert rc == 0, f'{len(errors)} code style errors:\n' + '\n'.join(errors)

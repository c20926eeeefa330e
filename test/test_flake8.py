"""ament_flake8 over the package (the ROS 2 linter, ROS 2 default configuration)."""
import pytest
from ament_flake8.main import main_with_errors

from conftest import ROOT


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    rc, errors = main_with_errors(argv=[str(ROOT / 'circumnav_ros'), str(ROOT / 'test'),
                                        str(ROOT / 'launch'), str(ROOT / 'setup.py')])
    assert rc == 0, f'{len(errors)} code style errors:\n' + '\n'.join(errors)

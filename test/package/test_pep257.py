"""ament_pep257 over the package's docstrings."""
import pytest
from ament_pep257.main import main

from conftest import ROOT


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    rc = main(argv=[str(ROOT / 'circumnav_ros'), str(ROOT / 'test')])
    assert rc == 0, 'Found code style errors / warnings'

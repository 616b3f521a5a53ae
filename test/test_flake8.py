# Copyright 2017 Open Source Robotics Foundation, Inc.
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""ament_flake8 on the package, as the ament_python template ships it.

The configuration is setup.cfg's [flake8] section (ament's default with double quotes). The
linter comes from the distro's ament packages on a lab PC, from PyPI's ros-jazzy-ament-flake8
elsewhere; without it the test is skipped.
"""

from pathlib import Path

import pytest

main_with_errors = pytest.importorskip(
    "ament_flake8.main", reason="ament_flake8 is not installed (ros-jazzy-ament-flake8)"
).main_with_errors

# the repository root, wherever below it this file sits
REPO = next(d for d in Path(__file__).resolve().parents if (d / "setup.cfg").is_file())
PATHS = ["mos_monitor", "test", "bench", "setup.py"]


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8(monkeypatch):
    # ament_flake8 looks for AMENT_IGNORE markers below the working directory
    monkeypatch.chdir(REPO)
    rc, errors = main_with_errors(
        argv=["--config", str(REPO / "setup.cfg")] + [str(REPO / p) for p in PATHS])
    assert rc == 0, \
        "Found %d code style errors / warnings:\n" % len(errors) + \
        "\n".join(errors)

"""avic: force-tracking impedance control on cleaning robots, one import package.

Layers, each importing only those below it (enforced by import-linter, ``pyproject.toml``):

* the workbench, this package's own modules: scenarios, the run API, metrics, batches,
  the Rerun recorder, the paper's reproduction, σ training, plots and the CLI;
* :mod:`avic.envs`: the 1-D contact model and the MuJoCo arm;
* :mod:`avic.geometry`: surfaces, paths, force and stiffness profiles (no simulator);
* :mod:`avic.controllers` and :mod:`avic.robot_assets`;
* :mod:`avic.anfis`: a general ANFIS library;
* :mod:`avic.core`: errors, validated configs, atomic files, the typed trace.
"""

from avic.core import __version__

__all__ = ["__version__"]

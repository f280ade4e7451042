"""The linear sum assignment solver, without the cost of importing ``scipy.optimize``.

``scipy.optimize.linear_sum_assignment`` is a compiled function in the
extension module ``scipy/optimize/_lsap``; importing it the usual way first runs
``scipy/optimize/__init__.py``, which loads linprog, the minimisers, scipy.linalg
and scipy.fft (about 0.3 s, most of a ``waldo map`` run on a small rig).  This
module loads that same extension straight from its file (no other code runs),
and falls back to the ordinary import if the file is not where scipy keeps it.
The function and its results are scipy's own.
"""
from __future__ import annotations

import importlib.machinery
import importlib.util
import os


def _load():
    try:
        spec = importlib.util.find_spec("scipy")
        folder = os.path.join(spec.submodule_search_locations[0], "optimize")
        for suffix in importlib.machinery.EXTENSION_SUFFIXES:
            path = os.path.join(folder, "_lsap" + suffix)
            if os.path.exists(path):
                loader = importlib.machinery.ExtensionFileLoader("scipy.optimize._lsap", path)
                mod = importlib.util.module_from_spec(
                    importlib.util.spec_from_file_location("scipy.optimize._lsap", path, loader=loader))
                loader.exec_module(mod)
                return mod.linear_sum_assignment
    except (ImportError, OSError, AttributeError, TypeError):
        pass
    from scipy.optimize import linear_sum_assignment as lsa
    return lsa


linear_sum_assignment = _load()

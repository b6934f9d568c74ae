"""Sphinx configuration of the API reference: ``sphinx-build -W -b html docs build/docs``.

Only the reStructuredText pages under ``docs/api/`` are built; the Markdown guides beside them
(``docs/*.md``) are read on their own and are not part of this build.
"""

import importlib.util

import torchrl_pmic

project = "torchrl-pmic"
author = "torchrl-pmic developers"
release = version = torchrl_pmic.__version__

extensions = ["sphinx.ext.autodoc", "sphinx.ext.napoleon"]
root_doc = "api/index"
source_suffix = {".rst": "restructuredtext"}
exclude_patterns = ["_build"]

# the docstrings follow TorchRL's: Google style (Args, Keyword Args, Returns, Examples) with reST markup
napoleon_google_docstring = True
napoleon_numpy_docstring = False
autodoc_member_order = "bysource"
autodoc_typehints = "signature"
# a method that overrides TorchRL's and has no docstring of its own shows none, not TorchRL's
autodoc_inherit_docstrings = False
autodoc_default_options = {"members": True, "show-inheritance": True}
# the Wildlife Rescue scenario subclasses VMAS's; with only the docs extra installed, VMAS is mocked
autodoc_mock_imports = [] if importlib.util.find_spec("vmas") else ["vmas"]

html_theme = "alabaster"
html_title = f"torchrl-pmic {release}"

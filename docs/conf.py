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

# other projects' names are ignored (no intersphinx: no network in CI); the package's own must all resolve
nitpicky = True
_OTHER_PROJECTS = r"(torch|tensordict|torchrl|collections\.abc|typing|numpy|hydra|omegaconf|pettingzoo|vmas|mujoco)"
_TYPE_WORDS = r"optional|sequence|callable|Tensor|NestedKey|TensorDictBase|nn\.Module|Compose"
nitpick_ignore_regex = [(r"py:.+", _OTHER_PROJECTS + r"(\..+)?"), (r"py:class", _TYPE_WORDS)]

html_theme = "alabaster"
html_title = f"torchrl-pmic {release}"


def _public_bases(app, name, obj, options, bases: list) -> None:
    """Shows a private base (``_EstimatorLoss``, ``_RunningAverage``) as its first public ancestor.

    A private base is not documented, so its name would be a broken reference under ``Bases:``.
    """
    public: list = []
    for base in bases:
        if isinstance(base, type) and base.__name__.startswith("_"):
            base = next(cls for cls in base.__mro__ if not cls.__name__.startswith("_"))
        if base not in public:
            public.append(base)
    bases[:] = public


def setup(app):
    app.connect("autodoc-process-bases", _public_bases)

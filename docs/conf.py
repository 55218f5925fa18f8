"""Sphinx configuration of the sb3-pip documentation (MyST Markdown pages, API from the docstrings).

Build (warnings are errors):

    .venv/bin/python -m sphinx -W --keep-going -b html docs docs/_build/html
"""

from __future__ import annotations

import sb3_pip

project = "sb3-pip"
author = "sb3-pip developers"
copyright = "sb3-pip developers"
release = sb3_pip.__version__
version = ".".join(release.split(".")[:2])

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.viewcode",
]

source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
root_doc = "index"
exclude_patterns = ["_build", "data", "Thumbs.db", ".DS_Store"]  # data/: benchmark output files, not pages

# --- MyST ------------------------------------------------------------------------------------------------------------
myst_enable_extensions = ["colon_fence", "deflist", "dollarmath"]
myst_heading_anchors = 3

# --- autodoc: the package is installed, nothing is mocked -------------------------------------------------------------
autodoc_member_order = "bysource"
autodoc_typehints = "description"  # types go into the parameter lists, next to the :param: text
autodoc_typehints_description_target = "documented_params"
autodoc_default_options = {"show-inheritance": True}
autoclass_content = "class"
autodoc_preserve_defaults = True  # defaults as written in the source: nn.ReLU, not <class ...ReLU>
python_use_unqualified_type_names = True

# --- HTML ------------------------------------------------------------------------------------------------------------
try:
    import furo  # noqa: F401

    html_theme = "furo"
except ImportError:  # the built-in theme when furo is not installed
    html_theme = "alabaster"
html_title = f"sb3-pip {release}"
html_static_path: list[str] = []


# --- class parameter types from __init__ ------------------------------------------------------------------------------
# With autodoc_typehints = "description", Sphinx records the parameter types of a class from
# ``typing.get_type_hints(cls)``, i.e. from the *class attribute* annotations, wherever a parameter has the name of an
# annotated attribute: ``PIP(policy: str | type[PIPPolicy])`` would be listed as ``policy (PIPPolicy)`` because the
# class declares ``policy: PIPPolicy``. This hook records the types of ``__init__``'s own parameters instead. Where
# the Sphinx internals it writes to are missing (another Sphinx version), it does nothing.
def _class_init_typehints(app, objtype, name, obj, options, signature, return_annotation):
    if objtype != "class" or not isinstance(obj, type) or "__init__" not in vars(obj):
        return None
    from sphinx.util import inspect as sphinx_inspect
    from sphinx.util.typing import stringify_annotation

    document = getattr(app.env, "current_document", None)
    annotations = getattr(document, "autodoc_annotations", None)
    if annotations is None:
        annotations = getattr(app.env, "temp_data", {}).get("annotations")
    if annotations is None or name not in annotations:
        return None
    try:
        init_signature = sphinx_inspect.signature(
            obj.__init__, bound_method=True, type_aliases=app.config.autodoc_type_aliases
        )
    except (TypeError, ValueError):
        return None
    for param in init_signature.parameters.values():
        if param.annotation is not param.empty:
            annotations[name][param.name] = stringify_annotation(param.annotation, "smart")
    return None


# --- no torch boilerplate -------------------------------------------------------------------------------------------
# Methods such as ``forward`` or ``get_extra_state`` that override torch.nn.Module's without a docstring of their own
# would show torch's generic text ("Define the computation performed at every call..."): leave them out.
def _skip_torch_inherited_docstrings(app, what, name, obj, skip, options):
    import torch

    if skip or what != "class" or not callable(obj) or getattr(obj, "__doc__", None) is not None:
        return None
    if hasattr(torch.nn.Module, name):
        return True
    return None


def setup(app):
    app.connect("autodoc-process-signature", _class_init_typehints)
    app.connect("autodoc-skip-member", _skip_torch_inherited_docstrings)

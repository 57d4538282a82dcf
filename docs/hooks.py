"""mkdocs hook: every public name of segjax has a docstring and a place in the API reference.

The public names are the members of ``segjax`` and ``segjax.fitting`` whose names do not start
with an underscore (submodules aside), and ``segjax.plotting.__all__``. Each must have a
docstring and appear in a ``::: segjax...`` directive of ``docs/api/`` (under this name or
another public name of the same object). A miss is logged as a
warning, which ``mkdocs build --strict`` turns into a failed build. The package is read
statically (griffe), not imported: the check needs neither JAX nor a device.
"""

from __future__ import annotations

import logging
import re
from pathlib import Path

log = logging.getLogger("mkdocs.hooks.segjax_api")

PUBLIC_MODULES = ("segjax", "segjax.fitting", "segjax.plotting")


def _public(module):
    """(name, object) of the public members of a griffe module."""
    exported = module.exports
    names = list(exported) if exported else [n for n in module.members if not n.startswith("_")]
    for name in names:
        member = module.members.get(name)
        if member is None:
            yield name, None
            continue
        target = member.final_target if member.is_alias else member
        if not target.is_module:
            yield name, target


def on_pre_build(config):
    import griffe

    root = Path(config["config_file_path"]).parent
    package = griffe.load("segjax", search_paths=[str(root)], resolve_aliases=True,
                          resolve_external=False)
    api_text = "\n".join(p.read_text(encoding="utf-8")
                         for p in sorted((root / "docs" / "api").glob("*.md")))
    documented = set()
    for directive in re.findall(r"^:::\s*(\S+)", api_text, flags=re.MULTILINE):
        documented.add(directive)
        try:
            member = package[directive.split(".", 1)[1]] if "." in directive else package
            documented.add((member.final_target if member.is_alias else member).path)
        except (KeyError, griffe.AliasResolutionError, griffe.CyclicAliasError):
            pass  # mkdocstrings reports a directive that does not resolve
    for module_path in PUBLIC_MODULES:
        module = package if module_path == "segjax" else package[module_path.split(".", 1)[1]]
        for name, target in _public(module):
            full = f"{module_path}.{name}"
            if target is None:
                log.warning("%s is listed in __all__ but not defined", full)
                continue
            if not (target.docstring and target.docstring.value.strip()):
                log.warning("public name %s (%s) has no docstring", full, target.path)
            if full not in documented and target.path not in documented:
                log.warning("public name %s is missing from the API reference (docs/api/: "
                            "add '::: %s')", full, full)

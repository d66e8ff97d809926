"""The C of the exports as real files: templates in the harness folder (``codegen/*.in.c``,
``*.in.h``, installed as ``casadi_rmpc._harness``), with ``@key@`` placeholders that ``render``
fills from the export's plan. ``@`` is no C token, so a placeholder never collides with code; a
template whose placeholders are not all filled, or that is given a key it does not have, is
refused (a typo would otherwise ship a folder that does not build)."""

from __future__ import annotations

import re

from ..errors import BackendError
from .harness import harness_dir

__all__ = ["render"]

_KEY = re.compile(r"@([A-Za-z_][A-Za-z0-9_]*)@")


def render(template: str, **values) -> str:
    """``template`` (a file name in the harness folder) with every ``@key@`` replaced by
    ``str(values[key])``."""
    text = (harness_dir() / template).read_text()
    keys = set(_KEY.findall(text))
    missing, unused = sorted(keys - set(values)), sorted(set(values) - keys)
    if missing or unused:
        raise BackendError(f"template {template}: placeholders without a value {missing}, values without a "
                           f"placeholder {unused}")
    return _KEY.sub(lambda m: str(values[m.group(1)]), text)

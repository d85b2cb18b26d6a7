"""The follower teams (domains), one file each, and the lookup from a scenario to its domain.

Importing this package imports every module in it (sorted by name), and each registers its
``Domain`` (``register_domain``): a new domain is one new file here, nothing else to edit.
"""

from __future__ import annotations

import importlib
import pkgutil

from ftf_mj.domains.base import (
    DOMAINS,
    Domain,
    Outputs,
    domain_names,
    domain_of,
    register_domain,
)


def _import_domains() -> None:
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if info.name != "base":
            importlib.import_module(f"{__name__}.{info.name}")


_import_domains()

__all__ = ["DOMAINS", "Domain", "Outputs", "domain_names", "domain_of", "register_domain"]

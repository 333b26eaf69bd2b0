"""What only some commands need is an install extra: `pip install 'utsim[report]'` and so on.

The core (`pip install utsim`, what `make demo` installs) runs scenarios and records them;
``report`` (matplotlib) draws figures, ``view`` (websockets, foxglove-sdk) serves the live view,
``secure`` (cryptography) writes TLS configurations, ``bench`` (psutil) measures, ``cluster``
(dask.distributed) runs a study's cases on a Dask cluster, and ``all`` is every one of them.
"""

from __future__ import annotations

import importlib

from utsim.errors import UtsimError

EXTRAS = {"report": ("matplotlib",), "view": ("websockets", "foxglove"), "secure": ("cryptography",),
          "bench": ("psutil",), "cluster": ("distributed",)}
"""Each extra and the modules it brings (pyproject.toml's [project.optional-dependencies])."""


def require(extra: str, option: str = "", modules: tuple[str, ...] | None = None) -> None:
    """UtsimError naming the extra to install when one of its modules (or `modules` of it) is missing.

    `option`: the command-line option that needs it, if only that option does.
    """
    for module in modules or EXTRAS[extra]:
        try:
            importlib.import_module(module)
        except ImportError:
            raise UtsimError(f"{option + ' ' if option else ''}needs the {module} package: pip install "
                             f"'utsim[{extra}]' (or `make install`, which installs every extra)") from None

"""The pip options that make ``make setup`` install PyTorch's CPU build: ``python tools/torch_index.py``.

``constraints.txt`` pins torch; on the public index the Linux wheel of that version is the CUDA
build, which pulls several GB of ``nvidia-*`` packages. PyTorch's CPU wheel index serves the same
version as ``<version>+cpu``, which the pin accepts (a local version label is ignored by ``==``)
and which pip prefers over the plain version when both are offered.

Prints ``--extra-index-url URL`` when the index at ``$TORCH_INDEX_URL`` (default
:data:`DEFAULT_INDEX`) answers for torch (``URL/torch/``, a PEP 503 project page; for a ``file://``
index the ``torch/`` folder), so that pip offers the CPU build beside its usual sources
(``PIP_INDEX_URL``, ``PIP_FIND_LINKS``, pip.conf). Otherwise it prints nothing, and one line on
stderr says that torch comes from pip's usual sources and what that costs. An empty
``TORCH_INDEX_URL`` skips the index. The exit status is 0 either way.

Only the standard library: it runs in the fresh venv before anything is installed.
"""

from __future__ import annotations

import os
import sys
import urllib.error
import urllib.parse
import urllib.request
from pathlib import Path

DEFAULT_INDEX = "https://download.pytorch.org/whl/cpu"
#: Seconds to wait for the index to answer before falling back to the default build.
TIMEOUT_S = 10.0
#: What the default build costs on Linux, for the notice (torch's CUDA wheels from PyPI).
DEFAULT_BUILD_COST = ("a local CPU wheel on PIP_FIND_LINKS or pip.conf is taken if there is one; "
                      "otherwise, on Linux, PyPI's is the CUDA build, several GB of downloads with its "
                      "nvidia-* packages, against about 190 MB for the CPU wheel")


def index_answers(url: str, timeout: float = TIMEOUT_S) -> tuple[bool, str]:
    """Whether the package index at ``url`` has a torch project page; and if not, why."""
    parsed = urllib.parse.urlparse(url)
    if parsed.scheme == "file":
        folder = Path(urllib.request.url2pathname(parsed.path)) / "torch"
        return (True, "") if folder.is_dir() else (False, f"{folder} is not a folder")
    if parsed.scheme not in ("http", "https"):
        return False, f"not an http(s) or file URL: {url!r}"
    try:
        with urllib.request.urlopen(url.rstrip("/") + "/torch/", timeout=timeout) as response:
            return (True, "") if response.status == 200 else (False, f"HTTP {response.status}")
    except urllib.error.HTTPError as exc:
        return False, f"HTTP {exc.code}"
    except (urllib.error.URLError, OSError, ValueError) as exc:
        reason = getattr(exc, "reason", exc)
        return False, str(reason) or type(exc).__name__


def main() -> int:
    url = os.environ.get("TORCH_INDEX_URL", DEFAULT_INDEX).strip()
    if not url:
        print(f"note: TORCH_INDEX_URL is empty: torch comes from pip's usual sources ({DEFAULT_BUILD_COST})",
              file=sys.stderr)
        return 0
    ok, why = index_answers(url)
    if ok:
        print(f"--extra-index-url {url}")
    else:
        print(f"note: the CPU wheel index {url} cannot be reached ({why}): torch comes from pip's usual "
              f"sources ({DEFAULT_BUILD_COST})", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

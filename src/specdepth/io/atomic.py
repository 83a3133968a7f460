"""Atomic file writes: an output file is either complete or absent, never partial."""

from __future__ import annotations

import os
import secrets
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def atomic_write(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success move it onto ``path``.

    The temporary file lives in the same folder (so ``os.replace`` is an atomic rename, never a
    cross-device copy) and keeps the final suffix: ``out/depth.png`` is written as
    ``out/.depth.png.tmp-<random>.png``, so writers that choose the format from the extension
    (OpenCV, OpenEXR) still work. If the block raises, the temporary file is deleted and the
    exception propagates; ``path`` is left as it was. The folder must exist.

    >>> with atomic_write("depth.png") as tmp:  # doctest: +SKIP
    ...     cv2.imwrite(str(tmp), depth_u16)
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{secrets.token_hex(4)}{path.suffix}")
    # Create it ourselves (O_EXCL: never clobber) with mode 0o666 so the umask applies as for
    # any ordinary file; tempfile.mkstemp would leave the final file readable by its owner only.
    os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise

"""SHA-256 sums of a shipped policy folder's tensor files, in ``sha256sum`` format (``SHA256SUMS``).

A truncated safetensors file fails to parse, but one whose values were changed (a bad copy, a hand edit, a
partial download patched up) still loads and silently runs other weights. `scan-export` writes the sums;
every load of a folder that has them checks them (``sha256sum -c SHA256SUMS`` checks the same by hand). A
`lerobot-train` checkpoint has no sums: it is checked by its header only.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

SUMS_FILE = "SHA256SUMS"


def sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def write_sums(folder: Path) -> Path:
    """Write :data:`SUMS_FILE` over every ``*.safetensors`` file of ``folder``."""
    folder = Path(folder)
    lines = [f"{sha256(path)}  {path.name}\n" for path in sorted(folder.glob("*.safetensors"))]
    (folder / SUMS_FILE).write_text("".join(lines))
    return folder / SUMS_FILE


def verify(folder: Path, names: list[str] | None = None) -> None:
    """Check the files of ``folder`` listed in its :data:`SUMS_FILE` (only ``names`` if given) against their
    sums; nothing to check when the folder has no sums file.

    Raises:
        ValueError: naming the first file that is missing or whose sum differs, and the fix.
    """
    folder = Path(folder)
    sums_path = folder / SUMS_FILE
    if not sums_path.is_file():
        return
    for line in sums_path.read_text().splitlines():
        expected, name = line.split(maxsplit=1)
        name = name.lstrip("*")  # sha256sum's binary-mode marker
        if names is not None and name not in names:
            continue
        path = folder / name
        if not path.is_file():
            raise ValueError(f"{path} is missing (listed in {sums_path}): copy or download the folder again.")
        if sha256(path) != expected:
            raise ValueError(
                f"{path} does not match its SHA-256 in {sums_path} (changed or damaged since scan-export): "
                "copy or download the folder again, or re-export it."
            )

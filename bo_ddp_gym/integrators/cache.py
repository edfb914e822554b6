"""Where generated code lives, and how it is kept sound: a per-user cache directory (BODDP_CACHE_DIR),
atomic writes, and manifests that say what a valid file is.

Every cache file is written under a temporary name and renamed, so a reader sees either nothing or a whole
file. A manifest (JSON: size and SHA-256 of each file it covers) is written after the files it describes;
a file is loaded only when it matches its manifest, so a truncated or overwritten file is rebuilt (with one
warning) instead of crashing the process (a truncated .so gives SIGBUS inside ctypes) or silently falling
back to the numpy code.
"""
from __future__ import annotations

import hashlib
import json
import os
import re
import tempfile
import warnings
from pathlib import Path


def configured_cache_dir() -> Path:
    """$BODDP_CACHE_DIR, else $XDG_CACHE_HOME/bo_ddp_gym, else ~/.cache/bo_ddp_gym (not created)."""
    env = os.environ.get("BODDP_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "bo_ddp_gym"


def fallback_cache_dir() -> Path:
    """A per-user directory under the system's temporary directory, for when the configured one is unwritable."""
    uid = os.getuid() if hasattr(os, "getuid") else os.getlogin()
    path = Path(tempfile.gettempdir()) / f"bo_ddp_gym-cache-{uid}"
    path.mkdir(mode=0o700, parents=True, exist_ok=True)
    return path


def cache_dir() -> Path:
    """The configured cache directory, created if missing; if it cannot be created, the per-user
    temporary one (with a warning). A directory that exists but is read-only is returned as it is:
    its files are used where valid (`load_or_build` falls back only when it has to write)."""
    path = configured_cache_dir()
    try:
        path.mkdir(parents=True, exist_ok=True)
        return path
    except OSError as err:
        fallback = fallback_cache_dir()
        warn_once(f"bo_ddp_gym: cache directory {path} is unusable ({err}); using {fallback}")
        return fallback


_WARNED: set = set()


def warn_once(message: str) -> None:
    """A RuntimeWarning, once per process and message."""
    if message not in _WARNED:
        _WARNED.add(message)
        warnings.warn(message, RuntimeWarning, stacklevel=3)


def safe_name(name: str) -> str:
    """A model name made safe as part of a file name (no path separators, no leading dots)."""
    cleaned = re.sub(r"[^A-Za-z0-9_.-]", "_", str(name)).lstrip(".")
    return cleaned[:64] or "model"


def write_atomic(path: Path, data: str | bytes) -> None:
    """Write a file so that concurrent readers see either nothing or the whole file."""
    mode = "wb" if isinstance(data, bytes) else "w"
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".tmp")
    try:
        with os.fdopen(fd, mode) as fh:
            fh.write(data)
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; a shared cache is readable like any other file
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def fingerprint(path: Path) -> dict:
    """{"size": bytes, "sha256": hex digest} of a file."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return {"size": path.stat().st_size, "sha256": digest.hexdigest()}


def write_manifest(manifest: Path, files: list[Path]) -> None:
    """Record the fingerprints of `files` (written before) in `manifest`, atomically."""
    write_atomic(manifest, json.dumps({p.name: fingerprint(p) for p in files}, indent=1))


def check_manifest(manifest: Path, files: list[Path]) -> str | None:
    """None if every file exists and matches its manifest entry, else what is wrong (for the warning)."""
    if not manifest.exists():
        present = [p.name for p in files if p.exists()]
        return f"files {present} have no manifest" if present else "missing"
    try:
        recorded = json.loads(manifest.read_text())
    except (OSError, ValueError) as err:
        return f"unreadable manifest {manifest.name} ({err})"
    for p in files:
        if not p.exists():
            return f"{p.name} is missing"
        entry = recorded.get(p.name) if isinstance(recorded, dict) else None
        if entry is None:
            return f"{p.name} is not in the manifest"
        size = p.stat().st_size
        if size != entry.get("size"):
            return f"{p.name} has {size} bytes, the manifest says {entry.get('size')}"
        if fingerprint(p)["sha256"] != entry.get("sha256"):
            return f"{p.name} does not match its recorded SHA-256"
    return None

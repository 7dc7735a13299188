"""``mosaic data download``: fetch the public CY101 feature files, verify sha256, write atomically,
resume."""

from __future__ import annotations

import hashlib
import http.client
import json
import os
import urllib.error
import urllib.request
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

CHUNK = 1 << 16


class DownloadError(RuntimeError):
    """A file could not be fetched or did not match its checksum; nothing half-written is left."""


@dataclass(frozen=True)
class RemoteFile:
    path: str  # where it goes under the data directory
    remote: str  # where it is under the URL base
    sha256: str
    size: int


def manifest() -> dict:
    return json.loads((resources.files("mosaic.data") / "cy101_manifest.json").read_text())


def remote_files() -> list[RemoteFile]:
    return [RemoteFile(**f) for f in manifest()["files"]]


def default_url_base() -> str:
    return manifest()["url_base"]


def sha256_of(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(CHUNK), b""):
            h.update(chunk)
    return h.hexdigest()


def _fetch(url: str, part: Path, timeout: float, size: int) -> None:
    """Append the rest of ``url`` to ``part`` (HTTP Range resumes a partial file), never past
    ``size`` bytes: a server sending more (an endless body) is stopped there and the part
    discarded."""
    have = part.stat().st_size if part.exists() else 0
    req = urllib.request.Request(url, headers={"Range": f"bytes={have}-"} if have else {})
    try:
        with urllib.request.urlopen(req, timeout=timeout) as resp:
            mode = "ab" if have and resp.status == 206 else "wb"
            written = have if mode == "ab" else 0
            with open(part, mode) as out:
                while chunk := resp.read(min(CHUNK, size + 1 - written)):
                    out.write(chunk)
                    written += len(chunk)
                    if written > size:
                        break
        if written > size:
            part.unlink()
            raise DownloadError(f"{url}: the server sent more than the expected {size} bytes; the download was "
                                "discarded")
    except urllib.error.HTTPError as e:
        if e.code == 416 and have:  # already complete
            return
        raise DownloadError(f"{url}: HTTP {e.code} {e.reason}") from e
    except (urllib.error.URLError, OSError, TimeoutError) as e:
        reason = getattr(e, "reason", e)
        raise DownloadError(f"cannot download {url}: {reason}") from e
    except http.client.HTTPException as e:  # e.g. IncompleteRead: the connection closed mid-file
        got = part.stat().st_size if part.exists() else 0
        raise DownloadError(
            f"cannot download {url}: {type(e).__name__} after {got} bytes; run again to resume"
        ) from e


def download(
    dest: str | Path,
    url_base: str | None = None,
    timeout: float = 30.0,
    progress: Callable[[str, str], None] | None = None,
) -> dict[str, str]:
    """Fetch every file into ``dest``; returns ``{path: "ok" | "downloaded"}``.

    Files already present with the right checksum are kept; a partial download (``.part``) resumes;
    a file is moved into place only once its sha256 matches. """
    dest = Path(dest)
    base = (url_base or os.environ.get("MOSAIC_URL_BASE") or default_url_base()).rstrip("/")
    status: dict[str, str] = {}
    for f in remote_files():
        target = dest / f.path
        if target.exists() and sha256_of(target) == f.sha256:
            status[f.path] = "ok"
            continue
        target.parent.mkdir(parents=True, exist_ok=True)
        part = target.with_name(target.name + ".part")
        if part.exists() and (part.stat().st_size > f.size
                              or (part.stat().st_size == f.size and sha256_of(part) != f.sha256)):
            part.unlink()  # a stale partial file that cannot be resumed: start again
        if not (part.exists() and part.stat().st_size == f.size):
            if progress:
                progress(f.path, "resuming" if part.exists() else "downloading")
            _fetch(f"{base}/{f.remote}", part, timeout, f.size)
        if not part.exists():
            raise DownloadError(f"{f.path}: nothing was received from {base}/{f.remote}")
        if part.stat().st_size > f.size or (part.stat().st_size == f.size and sha256_of(part) != f.sha256):
            got = sha256_of(part)
            part.unlink()
            raise DownloadError(
                f"{f.path}: checksum mismatch (expected sha256 {f.sha256}, got {got}); the download was "
                "discarded"
            )
        if part.stat().st_size < f.size:
            raise DownloadError(
                f"{f.path}: incomplete ({part.stat().st_size} of {f.size} bytes); run again to resume"
            )
        os.replace(part, target)
        status[f.path] = "downloaded"
    return status

"""What a run was trained on: every input file of its behaviors, by size and content, to refuse
resuming on other data.

The feature layout's files are small (a few MB) and hashed with sha256; the recordings of the raw
layouts can be gigabytes, so they are recorded by size and modification time (a change that keeps
both is not detected). """

from __future__ import annotations

import hashlib
from pathlib import Path

from mosaic.config import DatasetConfig
from mosaic.paths import resolve_data_dir


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def input_files(config: DatasetConfig, behaviors: list[str]) -> dict[str, tuple[str, Path]]:
    """``{relative path: (behavior or "", path)}`` of the files a run on ``behaviors`` reads."""
    root = resolve_data_dir(config.root)
    out: dict[str, tuple[str, Path]] = {}
    if config.layout == "features":
        from mosaic.data.layouts.features import modality_files

        feats = root / "features"
        if feats.is_dir():
            for b in behaviors:
                for p in modality_files(feats, b).values():
                    out[str(p.relative_to(root))] = (b, p)
        return out
    if root.is_dir():
        for p in sorted(root.rglob("*")):
            if p.is_file() and not p.is_symlink():
                rel = p.relative_to(root)
                owner = next((b for b in behaviors if b in rel.parts), "")
                out[str(rel)] = (owner, p)
    return out


def fingerprint(config: DatasetConfig, behaviors: list[str]) -> dict[str, dict]:
    """``{relative path: {"behavior", "size", "sha256" | "mtime_ns"}}`` of every input file."""
    out = {}
    for rel, (b, p) in input_files(config, behaviors).items():
        st = p.stat()
        entry: dict = {"behavior": b, "size": st.st_size}
        if config.layout == "features":
            entry["sha256"] = _sha256(p)
        else:
            entry["mtime_ns"] = st.st_mtime_ns
        out[rel] = entry
    return out


#: what identifies a file's content in a fingerprint entry (its ``behavior`` is who reads it, not
#: what it holds)
CONTENT_KEYS = ("size", "sha256", "mtime_ns")


def changed_inputs(recorded: dict[str, dict], now: dict[str, dict], behaviors: list[str]) -> list[str]:
    """Why the inputs of ``behaviors`` differ from those recorded: one line per changed, gone or new
    file."""
    why = []
    for rel, old in sorted(recorded.items()):
        if old.get("behavior") not in behaviors and old.get("behavior"):
            continue
        new = now.get(rel)
        if new is None:
            why.append(f"{rel} is gone")
            continue
        # the content only: a file recorded before its behavior was trained (owned by none) is no
        # change
        diff = ", ".join(f"{k} {old.get(k)} -> {new.get(k)}" for k in CONTENT_KEYS if old.get(k) != new.get(k))
        if diff:
            why.append(f"{rel} changed ({diff})")
    trained = {e.get("behavior") for e in recorded.values()}
    for rel, new in sorted(now.items()):
        if rel not in recorded and new["behavior"] in trained:
            why.append(f"{rel} is new")
    return why

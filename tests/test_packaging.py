"""The installed distribution's metadata: its licences (PEP 639: an SPDX expression, and the licence
files of what it ships, mosaic's own and those of the bundled third-party files, inside the
installed metadata)."""

from __future__ import annotations

import importlib.metadata

THIRD_PARTY = ("src/mosaic/text/resources/LICENSE-CLIP-BPE.txt", "src/mosaic/encoders/frozen/LICENSE-aisfx.txt")


def test_the_distribution_declares_its_licence_and_ships_the_files() -> None:
    dist = importlib.metadata.distribution("mosaic-multisensory")
    assert dist.metadata["License-Expression"] == "MIT"
    assert set(dist.metadata.get_all("License-File") or []) >= {"LICENSE", *THIRD_PARTY}
    assert (dist.read_text("licenses/LICENSE") or "").startswith("MIT License")
    for path in THIRD_PARTY:
        assert len(dist.read_text(f"licenses/{path}") or "") > 100  # the licence text itself, not an empty file

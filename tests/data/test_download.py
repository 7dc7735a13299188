"""``mosaic data download`` against a local mirror on 127.0.0.1 that serves the shared CY101
copy."""

from __future__ import annotations

import filecmp
import socket
import threading
import urllib.parse
from collections.abc import Iterator
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest

import mosaic.data.download as dl
from mosaic.cli import main
from mosaic.data.download import DownloadError, RemoteFile, download, remote_files, sha256_of


@dataclass
class Mirror:
    """What the local server serves and what it was asked for."""

    root: Path
    url: str = ""
    requests: list[tuple[str, str | None]] = field(default_factory=list)  # (remote path, Range header)
    altered: set[str] = field(default_factory=set)  # remote paths served with one byte changed
    truncate: dict[str, int] = field(default_factory=dict)  # remote path -> bytes sent before hanging up
    honour_range: bool = True
    endless: set[str] = field(default_factory=set)  # remote paths whose body never ends (no Content-Length)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def local(self, remote: str) -> Path:
        """The remote layout: ``sensorimotor_features/<f>`` is ``features/<f>``; other names are the
        same."""
        prefix = "sensorimotor_features/"
        return self.root / "features" / remote[len(prefix):] if remote.startswith(prefix) else self.root / remote

    def body(self, remote: str) -> bytes:
        data = self.local(remote).read_bytes()
        if remote in self.altered:
            mid = len(data) // 2
            data = data[:mid] + bytes([data[mid] ^ 0xFF]) + data[mid + 1:]
        return data


class _Handler(BaseHTTPRequestHandler):
    server: _MirrorServer

    def log_message(self, format: str, *args: object) -> None:  # keep the test output quiet
        pass

    def do_GET(self) -> None:
        mirror = self.server.mirror
        remote = urllib.parse.unquote(self.path.lstrip("/"))
        rng = self.headers.get("Range")
        with mirror.lock:
            mirror.requests.append((remote, rng))
        path = mirror.local(remote)
        if ".." in remote or not path.is_file():
            self.send_error(404, "not found")
            return
        if remote in mirror.endless:
            self.send_response(200)
            self.end_headers()
            try:
                for _ in range(20_000):  # 1.3 GB at most, should the client never stop
                    self.wfile.write(b"x" * 65536)
            except OSError:
                pass
            self.close_connection = True
            return
        data = mirror.body(remote)
        start = 0
        if rng and mirror.honour_range:
            start = int(rng.removeprefix("bytes=").split("-")[0])
            if start >= len(data):
                self.send_response(416)
                self.send_header("Content-Range", f"bytes */{len(data)}")
                self.send_header("Content-Length", "0")
                self.end_headers()
                return
            self.send_response(206)
            self.send_header("Content-Range", f"bytes {start}-{len(data) - 1}/{len(data)}")
        else:
            self.send_response(200)
        body = data[start:]
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        cut = mirror.truncate.get(remote)
        if cut is not None:
            self.wfile.write(body[:cut])
            self.wfile.flush()
            self.close_connection = True
            self.connection.shutdown(socket.SHUT_RDWR)
            return
        self.wfile.write(body)


class _MirrorServer(ThreadingHTTPServer):
    daemon_threads = True
    mirror: Mirror


@pytest.fixture
def mirror(real_data: Path) -> Iterator[Mirror]:
    server = _MirrorServer(("127.0.0.1", 0), _Handler)
    server.mirror = Mirror(root=real_data, url=f"http://127.0.0.1:{server.server_address[1]}")
    thread = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True)
    thread.start()
    try:
        yield server.mirror
    finally:
        server.shutdown()
        server.server_close()
        thread.join(5)


def _only(monkeypatch: pytest.MonkeyPatch, *paths: str) -> list[RemoteFile]:
    """Restrict the manifest to a few files (keeps a test fast)."""
    files = {f.path: f for f in remote_files()}
    chosen = [files[p] for p in paths]
    monkeypatch.setattr(dl, "remote_files", lambda: list(chosen))
    return chosen


def _dead_url() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    return f"http://127.0.0.1:{port}"  # nothing listens there any more


# ---- the manifest
# -------------------------------------------------------------------------------------------


def test_manifest_lists_the_public_cy101_files(real_data: Path) -> None:
    files = remote_files()
    assert len(files) == 50
    paths = {f.path for f in files}
    assert len(paths) == 50
    assert {p for p in paths if p.startswith("features/")} == {
        f"features/{p.name}" for p in (real_data / "features").iterdir() if p.name != ".DS_Store"
    }
    feature_txt = {p for p in paths if p.startswith("features/") and p.endswith(".txt")}
    assert len(feature_txt) == 48
    assert {"cy101_labels.csv", "objects_weight_height.txt"} <= paths
    assert not any(p.endswith(".DS_Store") for p in paths)  # macOS folder metadata is not data
    for f in files:
        assert len(f.sha256) == 64 and int(f.sha256, 16) >= 0
        assert f.size > 0
        if f.path.startswith("features/"):
            assert f.remote == "sensorimotor_features/" + f.path.removeprefix("features/")
        else:
            assert f.remote == f.path
    assert 28_000_000 < sum(f.size for f in files) < 32_000_000
    assert dl.default_url_base().startswith("https://")


# ---- downloads from the local mirror
# ------------------------------------------------------------------------


def test_full_download_through_the_cli_matches_the_shared_copy(
    mirror: Mirror, real_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    dest = tmp_path / "cy101"
    assert main(["data", "download", "--dest", str(dest), "--url-base", mirror.url]) == 0
    out = capsys.readouterr()
    assert "50 files verified" in out.out and "50 downloaded" in out.out
    assert "downloading features/tap_audio.txt" in out.err
    files = remote_files()
    assert sorted(r for r, _ in mirror.requests) == sorted(f.remote for f in files)
    for f in files:
        got = dest / f.path
        assert filecmp.cmp(got, real_data / f.path, shallow=False), f.path
        assert sha256_of(got) == f.sha256
    assert not list(dest.rglob("*.part")) and not list(dest.rglob("*.tmp"))

    # a second run verifies what is there and fetches nothing
    n = len(mirror.requests)
    assert main(["data", "download", "--dest", str(dest), "--url-base", mirror.url]) == 0
    assert "50 files verified" in capsys.readouterr().out
    assert len(mirror.requests) == n
    assert download(dest, mirror.url) == {f.path: "ok" for f in files}
    assert len(mirror.requests) == n


def test_download_then_load(mirror: Mirror, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from mosaic.data.layouts.features import load_behavior

    _only(monkeypatch, "features/look_color.txt", "features/look_surf.txt")
    status = download(tmp_path, mirror.url)
    assert status == {"features/look_color.txt": "downloaded", "features/look_surf.txt": "downloaded"}
    assert len(load_behavior("look", tmp_path)) == 498


def test_partial_file_resumes_with_a_range_request(
    mirror: Mirror, real_data: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (f,) = _only(monkeypatch, "features/crush_audio.txt")
    part = tmp_path / "features" / "crush_audio.txt.part"
    part.parent.mkdir(parents=True)
    half = f.size // 3
    part.write_bytes((real_data / f.path).read_bytes()[:half])
    seen: list[tuple[str, str]] = []
    status = download(tmp_path, mirror.url, progress=lambda p, s: seen.append((p, s)))
    assert status == {f.path: "downloaded"}
    assert seen == [(f.path, "resuming")]
    assert mirror.requests == [(f.remote, f"bytes={half}-")]
    assert filecmp.cmp(tmp_path / f.path, real_data / f.path, shallow=False)
    assert not part.exists()


def test_server_without_range_support_still_gives_the_right_file(
    mirror: Mirror, real_data: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (f,) = _only(monkeypatch, "features/tap_flow.txt")
    mirror.honour_range = False
    part = tmp_path / "features" / "tap_flow.txt.part"
    part.parent.mkdir(parents=True)
    part.write_bytes((real_data / f.path).read_bytes()[:1000])
    assert download(tmp_path, mirror.url) == {f.path: "downloaded"}
    assert mirror.requests == [(f.remote, "bytes=1000-")]  # asked for a range, got the whole file (200)
    assert filecmp.cmp(tmp_path / f.path, real_data / f.path, shallow=False)


def test_connection_lost_mid_file_keeps_the_part_and_resumes(
    mirror: Mirror, real_data: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (f,) = _only(monkeypatch, "features/grasp_vibro.txt")
    mirror.truncate[f.remote] = 200_000
    with pytest.raises(DownloadError, match="run again to resume"):
        download(tmp_path, mirror.url)
    part = tmp_path / "features" / "grasp_vibro.txt.part"
    assert part.stat().st_size == 200_000
    assert not (tmp_path / f.path).exists()
    mirror.truncate.clear()
    assert download(tmp_path, mirror.url) == {f.path: "downloaded"}
    assert mirror.requests[-1] == (f.remote, "bytes=200000-")
    assert filecmp.cmp(tmp_path / f.path, real_data / f.path, shallow=False)
    assert not part.exists()


def test_wrong_checksum_is_a_clear_error_and_leaves_no_target(
    mirror: Mirror, real_data: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    good, bad, later = _only(monkeypatch, "features/tap_flow.txt", "features/push_flow.txt", "cy101_labels.csv")
    mirror.altered.add(bad.remote)
    with pytest.raises(DownloadError) as e:
        download(tmp_path, mirror.url)
    msg = str(e.value)
    assert "features/push_flow.txt" in msg and "checksum mismatch" in msg and bad.sha256 in msg
    assert filecmp.cmp(tmp_path / good.path, real_data / good.path, shallow=False)
    assert not (tmp_path / bad.path).exists()
    assert not (tmp_path / "features" / "push_flow.txt.part").exists()
    assert not (tmp_path / later.path).exists()
    # once the mirror is right again the same command completes
    mirror.altered.clear()
    assert download(tmp_path, mirror.url) == {good.path: "ok", bad.path: "downloaded", later.path: "downloaded"}
    assert filecmp.cmp(tmp_path / bad.path, real_data / bad.path, shallow=False)


def test_wrong_checksum_through_the_cli(
    mirror: Mirror, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    (f,) = _only(monkeypatch, "objects_weight_height.txt")
    mirror.altered.add(f.remote)
    rc = main(["data", "download", "--dest", str(tmp_path), "--url-base", mirror.url])
    assert rc != 0
    err = capsys.readouterr().err
    assert "mosaic: error:" in err and "checksum mismatch" in err and "objects_weight_height.txt" in err
    assert not (tmp_path / f.path).exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_corrupt_partial_file_is_caught_by_the_checksum(
    mirror: Mirror, real_data: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (f,) = _only(monkeypatch, "features/tap_flow.txt")
    part = tmp_path / "features" / "tap_flow.txt.part"
    part.parent.mkdir(parents=True)
    part.write_bytes(b"X" * 5000)  # the right length of prefix, the wrong bytes
    with pytest.raises(DownloadError, match="checksum mismatch"):
        download(tmp_path, mirror.url)
    assert not part.exists() and not (tmp_path / f.path).exists()
    assert download(tmp_path, mirror.url) == {f.path: "downloaded"}
    assert filecmp.cmp(tmp_path / f.path, real_data / f.path, shallow=False)


def test_oversized_partial_file_starts_again(
    mirror: Mirror, real_data: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (f,) = _only(monkeypatch, "features/tap_flow.txt")
    part = tmp_path / "features" / "tap_flow.txt.part"
    part.parent.mkdir(parents=True)
    part.write_bytes(b"junk" * (f.size // 2))
    assert download(tmp_path, mirror.url) == {f.path: "downloaded"}
    assert mirror.requests == [(f.remote, None)]
    assert filecmp.cmp(tmp_path / f.path, real_data / f.path, shallow=False)


def test_complete_partial_file_is_moved_without_a_request(
    mirror: Mirror, real_data: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (f,) = _only(monkeypatch, "features/tap_flow.txt")
    part = tmp_path / "features" / "tap_flow.txt.part"
    part.parent.mkdir(parents=True)
    part.write_bytes((real_data / f.path).read_bytes())
    assert download(tmp_path, mirror.url) == {f.path: "downloaded"}
    assert mirror.requests == []
    assert filecmp.cmp(tmp_path / f.path, real_data / f.path, shallow=False)


def test_damaged_existing_file_is_fetched_again(
    mirror: Mirror, real_data: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (f,) = _only(monkeypatch, "features/tap_flow.txt")
    target = tmp_path / f.path
    target.parent.mkdir(parents=True)
    target.write_bytes(b"not the features\n")
    assert download(tmp_path, mirror.url) == {f.path: "downloaded"}
    assert filecmp.cmp(target, real_data / f.path, shallow=False)


def test_url_base_from_the_environment(
    mirror: Mirror, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (f,) = _only(monkeypatch, "cy101_labels.csv")
    monkeypatch.setenv("MOSAIC_URL_BASE", mirror.url + "/")
    assert download(tmp_path) == {f.path: "downloaded"}
    assert mirror.requests == [(f.remote, None)]


def test_file_missing_on_the_server_is_a_clear_error(
    mirror: Mirror, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    ghost = RemoteFile(path="features/ghost.txt", remote="sensorimotor_features/ghost.txt", sha256="0" * 64, size=3)
    monkeypatch.setattr(dl, "remote_files", lambda: [ghost])
    with pytest.raises(DownloadError, match=r"sensorimotor_features/ghost.txt: HTTP 404"):
        download(tmp_path, mirror.url)
    assert not (tmp_path / ghost.path).exists()


def test_dead_server_is_a_clear_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    _only(monkeypatch, "features/tap_flow.txt")
    url = _dead_url()
    with pytest.raises(DownloadError, match=rf"cannot download {url}/sensorimotor_features/tap_flow.txt"):
        download(tmp_path, url, timeout=5)
    assert not (tmp_path / "features" / "tap_flow.txt").exists()
    assert not (tmp_path / "features" / "tap_flow.txt.part").exists()
    rc = main(["data", "download", "--dest", str(tmp_path), "--url-base", url])
    assert rc == 2
    err = capsys.readouterr().err
    assert "mosaic: error: cannot download" in err and "refused" in err.lower()


def test_endless_body_stops_at_the_manifest_size(mirror: Mirror, tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    (f,) = _only(monkeypatch, "objects_weight_height.txt")
    mirror.endless.add(f.remote)
    with pytest.raises(DownloadError, match=f"sent more than the expected {f.size} bytes"):
        download(tmp_path, mirror.url)
    assert not (tmp_path / f.path).exists()
    assert not (tmp_path / (f.path + ".part")).exists()

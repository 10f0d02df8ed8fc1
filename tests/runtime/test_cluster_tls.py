"""Sweeps on a Dask cluster with TLS: a private CA made with openssl, a TLS scheduler and worker on
127.0.0.1, the sweep's rows identical to a serial sweep; clients without certificates or with a
certificate of another CA refused by name (exit 2); the local cluster on loopback only."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from solardeploy.modeling.config import ConfigError
from solardeploy.runtime.montecarlo.cluster_security import TlsFiles, client_security, is_loopback
from solardeploy.runtime.montecarlo.sweep import _dask_client
from solardeploy.tests.conftest import solardeploy_cli

pytest.importorskip("distributed")
pytestmark = pytest.mark.skipif(shutil.which("openssl") is None, reason="openssl is not installed")

SWEEP = ("montecarlo", "--runs", "6", "--seed", "2", "--no-plots", "--batch-size", "2")


def _openssl(*args: str, cwd: Path) -> None:
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True)


def make_ca(folder: Path, name: str, days: int = 2) -> dict[str, Path]:
    """A private CA ``name`` and one certificate it signs for 127.0.0.1, valid for ``days`` (-1: it
    expired yesterday) (all PEM, in ``folder``)."""
    folder.mkdir(parents=True, exist_ok=True)
    _openssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", f"{name}-ca.key", "-out",
             f"{name}-ca.pem", "-days", "2", "-subj", f"/CN={name} test CA", cwd=folder)
    _openssl("req", "-newkey", "rsa:2048", "-nodes", "-keyout", f"{name}.key", "-out", f"{name}.csr", "-subj",
             "/CN=127.0.0.1", cwd=folder)
    (folder / "san.ext").write_text("subjectAltName=IP:127.0.0.1,DNS:localhost\n")
    _openssl("x509", "-req", "-in", f"{name}.csr", "-CA", f"{name}-ca.pem", "-CAkey", f"{name}-ca.key",
             "-CAcreateserial", "-out", f"{name}.pem", "-days", str(days), "-extfile", "san.ext", cwd=folder)
    return {"ca": folder / f"{name}-ca.pem", "cert": folder / f"{name}.pem", "key": folder / f"{name}.key"}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _tls_flags(files: dict[str, Path]) -> list[str]:
    return ["--tls-ca-file", str(files["ca"]), "--tls-cert", str(files["cert"]), "--tls-key", str(files["key"])]


@pytest.fixture(scope="module")
def tls_cluster(tmp_path_factory) -> Iterator[tuple[str, dict[str, Path], Path]]:
    """A TLS scheduler and one worker on 127.0.0.1 with the certificates of the ``lab`` CA."""
    folder = tmp_path_factory.mktemp("tls")
    lab = make_ca(folder / "certs", "lab")
    port = _free_port()
    address = f"tls://127.0.0.1:{port}"
    scheduler = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--protocol", "tls",
                                  "--host", "127.0.0.1", "--port", str(port), "--no-dashboard",
                                  *_tls_flags(lab)],
                                 cwd=folder, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                 start_new_session=True)
    worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--nworkers", "1",
                               "--nthreads", "1", "--no-dashboard", *_tls_flags(lab)], cwd=folder,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        yield address, lab, folder
    finally:
        for proc in (worker, scheduler):
            os.killpg(proc.pid, signal.SIGTERM)
        for proc in (worker, scheduler):
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()


def test_a_tls_sweep_gives_the_rows_of_a_serial_sweep(tls_cluster, tmp_path):
    address, lab, _ = tls_cluster
    serial = solardeploy_cli(*SWEEP, "--scheduler", "serial", "--out", "serial", cwd=tmp_path)
    assert serial.returncode == 0, serial.stderr
    t0 = time.perf_counter()
    tls = solardeploy_cli(*SWEEP, "--scheduler", address, *_tls_flags(lab), "--workers", "1", "--out", "tls",
                          cwd=tmp_path, timeout=300)
    print(f"TLS sweep of 6 runs: {time.perf_counter() - t0:.1f} s")
    assert tls.returncode == 0, tls.stderr
    assert "warning" not in tls.stderr
    assert (tmp_path / "tls" / "runs.csv").read_text() == (tmp_path / "serial" / "runs.csv").read_text()


def test_a_client_without_certificates_is_refused_by_name(tls_cluster, tmp_path):
    address, _, _ = tls_cluster
    proc = solardeploy_cli(*SWEEP, "--scheduler", address, "--out", "mc", cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "needs --tls-ca-file and --tls-cert" in proc.stderr
    assert not (tmp_path / "mc").exists()


def test_a_certificate_of_another_ca_is_refused_by_the_scheduler(tls_cluster, tmp_path):
    address, lab, _ = tls_cluster
    other = make_ca(tmp_path / "other", "other")
    t0 = time.perf_counter()
    proc = solardeploy_cli(*SWEEP, "--scheduler", address, "--tls-ca-file", str(lab["ca"]), "--tls-cert",
                           str(other["cert"]), "--tls-key", str(other["key"]), "--out", "mc", cwd=tmp_path,
                           timeout=120)
    assert time.perf_counter() - t0 < 60
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "no Dask scheduler accepted a TLS connection" in proc.stderr and address in proc.stderr
    # the likely cause, from the files: the client's certificate is another CA's
    assert "most likely: --tls-cert is issued by commonName=other test CA" in proc.stderr
    assert "not by the CA of --tls-ca-file (commonName=lab test CA)" in proc.stderr
    assert not (tmp_path / "mc").exists()  # "nothing was written": not even the folder


def test_an_expired_client_certificate_is_named_before_connecting(tls_cluster, tmp_path):
    address, _, _ = tls_cluster
    expired = make_ca(tmp_path / "expired", "expired", days=-1)
    proc = solardeploy_cli(*SWEEP, "--scheduler", address, "--tls-ca-file", str(expired["ca"]), "--tls-cert",
                           str(expired["cert"]), "--tls-key", str(expired["key"]), "--out", "mc", cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert f"--tls-cert = {str(expired['cert'])!r}: the certificate expired on" in proc.stderr
    assert not (tmp_path / "mc").exists()


@pytest.mark.parametrize("address", ["tcp://127.0.0.1:99999", "tls://127.0.0.1:port"])
def test_a_scheduler_address_without_a_port_number_names_the_option(tmp_path, address):
    proc = solardeploy_cli(*SWEEP, "--scheduler", address, "--out", "mc", cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert f"--scheduler = {address!r}" in proc.stderr
    assert not (tmp_path / "mc").exists()


@pytest.mark.parametrize("damage", ["missing", "not PEM", "key of another certificate"])
def test_a_missing_or_unusable_certificate_file_is_named(tls_cluster, tmp_path, damage):
    address, lab, _ = tls_cluster
    flags = {"--tls-ca-file": str(lab["ca"]), "--tls-cert": str(lab["cert"]), "--tls-key": str(lab["key"])}
    if damage == "missing":
        flags["--tls-cert"] = str(tmp_path / "nowhere.pem")
        named = f"--tls-cert = {flags['--tls-cert']!r}: no such file"
    elif damage == "not PEM":
        (tmp_path / "ca.pem").write_text("not a certificate\n")
        flags["--tls-ca-file"] = str(tmp_path / "ca.pem")
        named = "--tls-ca-file"
    else:
        other = make_ca(tmp_path / "other", "other")
        flags["--tls-key"] = str(other["key"])
        named = "OpenSSL cannot load the certificate and its private key"
    proc = solardeploy_cli(*SWEEP, "--scheduler", address, *[w for kv in flags.items() for w in kv],
                           "--out", "mc", cwd=tmp_path)
    assert proc.returncode == 2 and named in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "mc").exists()


def test_the_local_cluster_listens_on_loopback_only():
    with _dask_client("local", 1) as client:
        info = client.scheduler_info()
        addresses = [client.scheduler.address, *info["workers"]]
    hosts = [a.split("://", 1)[1].rsplit(":", 1)[0] for a in addresses]
    assert len(hosts) == 2 and all(is_loopback(h) for h in hosts), addresses


def test_plain_tcp_off_this_machine_is_warned_about_and_tls_files_need_tls(capsys):
    assert client_security("tcp://127.0.0.1:8786", TlsFiles()) is None
    assert "warning" not in capsys.readouterr().err
    client_security("tcp://10.1.2.3:8786", TlsFiles())
    assert "plain TCP" in capsys.readouterr().err
    with pytest.raises(ConfigError, match="are for a tls:// scheduler"):
        client_security("tcp://127.0.0.1:8786", TlsFiles(ca_file="ca.pem"))
    with pytest.raises(ConfigError, match="--scheduler = 'http://x:1'"):
        client_security("http://x:1", TlsFiles())

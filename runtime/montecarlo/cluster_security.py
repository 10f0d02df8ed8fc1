"""How a sweep's client talks to a Dask scheduler: TLS with certificates, or plain TCP only where that
is safe.

A Dask scheduler accepts any client that reaches its port, and a client runs arbitrary code on
every worker (tasks and results are pickled), so a ``tcp://`` scheduler must only be reachable by
trusted users: a warning is printed when one is used with a host other than the loopback
interface. A ``tls://HOST:PORT`` scheduler is reached with a :class:`distributed.security.Security`
that requires encryption and presents the client's certificate, signed by the cluster's CA. The
files come from ``--tls-ca-file``, ``--tls-cert`` and ``--tls-key``, or, where those are not
given, from Dask's own configuration (``distributed.comm.tls.ca-file``,
``distributed.comm.tls.client.cert`` and ``.key``, as ``dask scheduler`` and ``dask worker`` read
them). Each file is checked (readable, PEM that OpenSSL loads) before anything is written.
"""

from __future__ import annotations

import ipaddress
import ssl
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from solardeploy.modeling.config import ConfigError

SCHEMES = ("tcp", "tls")


@dataclass(frozen=True)
class TlsFiles:
    """The client's TLS files (paths as given; key None when it is appended to the certificate)."""

    ca_file: str | None = None
    cert: str | None = None
    key: str | None = None

    def given(self) -> bool:
        return any((self.ca_file, self.cert, self.key))


def scheduler_scheme(scheduler: str) -> str | None:
    """``tcp`` or ``tls`` for a scheduler address, None for ``serial`` and ``local``; ConfigError
    for anything else."""
    if scheduler in ("serial", "local"):
        return None
    parts = urlsplit(scheduler)
    if parts.scheme not in SCHEMES or not parts.hostname or parts.port is None:
        raise ConfigError(f"--scheduler = {scheduler!r}: allowed serial, local, tls://HOST:PORT (a Dask "
                          "scheduler with TLS) or tcp://HOST:PORT (only where no untrusted user can reach it)")
    return parts.scheme


def is_loopback(host: str) -> bool:
    """Whether ``host`` names this machine's loopback interface."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _readable(option: str, path: str) -> str:
    p = Path(path)
    if not p.is_file():
        what = "is a folder" if p.is_dir() else "no such file"
        raise ConfigError(f"{option} = {path!r}: {what}; give the PEM file")
    try:
        with p.open("rb") as fh:
            fh.read(1)
    except OSError as exc:
        raise ConfigError(f"{option} = {path!r}: cannot be read ({exc.strerror})") from None
    return str(p)


def _configured(files: TlsFiles) -> TlsFiles:
    """The flags, completed from Dask's configuration where a flag is not given."""
    import dask.config

    return TlsFiles(files.ca_file or dask.config.get("distributed.comm.tls.ca-file", None),
                    files.cert or dask.config.get("distributed.comm.tls.client.cert", None),
                    files.key or dask.config.get("distributed.comm.tls.client.key", None))


def checked_tls_files(files: TlsFiles) -> TlsFiles:
    """The TLS files after checking that OpenSSL loads them (ConfigError naming the file)."""
    files = _configured(files)
    missing = [opt for opt, value in (("--tls-ca-file", files.ca_file), ("--tls-cert", files.cert))
               if not value]
    if missing:
        raise ConfigError(f"--scheduler tls://...: needs {' and '.join(missing)} (or Dask's configuration "
                          "distributed.comm.tls.ca-file / distributed.comm.tls.client.cert): a TLS scheduler "
                          "admits only clients with a certificate of its CA")
    ca = _readable("--tls-ca-file", files.ca_file)
    cert = _readable("--tls-cert", files.cert)
    key = _readable("--tls-key", files.key) if files.key else None
    try:
        ssl.create_default_context(cafile=ca)
    except (ssl.SSLError, ValueError) as exc:
        raise ConfigError(f"--tls-ca-file = {ca!r}: not a PEM CA certificate OpenSSL can load "
                          f"({exc})") from None
    context = ssl.SSLContext(ssl.PROTOCOL_TLS_CLIENT)
    try:
        context.load_cert_chain(cert, key)
    except ssl.SSLError as exc:
        what = "--tls-cert/--tls-key" if key else "--tls-cert (certificate and key in one file)"
        given = f"{cert!r}, {key!r}" if key else repr(cert)
        raise ConfigError(f"{what} = {given}: OpenSSL cannot load the certificate and its private key "
                          f"({exc.reason or exc}); give a PEM certificate and its key") from None
    return TlsFiles(ca, cert, key)


def client_security(scheduler: str, files: TlsFiles) -> Any | None:
    """The ``security`` argument of the sweep's Dask client: a Security requiring encryption for
    ``tls://``, None otherwise (with the warning for a ``tcp://`` scheduler off this machine)."""
    scheme = scheduler_scheme(scheduler)
    if scheme != "tls":
        if files.given():
            raise ConfigError(f"--tls-ca-file, --tls-cert and --tls-key are for a tls:// scheduler; "
                              f"--scheduler is {scheduler!r}")
        host = urlsplit(scheduler).hostname if scheme == "tcp" else None
        if host is not None and not is_loopback(host):
            print(f"solardeploy: warning: {scheduler} is plain TCP: anyone who can reach that port can run "
                  f"code "
                  "on every worker; use it only on a network no untrusted user can reach, or start the "
                  "scheduler with TLS and use tls:// (see the README)", file=sys.stderr)
        return None
    from distributed.security import Security

    checked = checked_tls_files(files)
    return Security(tls_ca_file=checked.ca_file, tls_client_cert=checked.cert, tls_client_key=checked.key,
                    require_encryption=True)

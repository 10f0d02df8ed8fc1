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
import time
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
    try:
        port = parts.port
    except ValueError as exc:  # urllib: "Port out of range 0-65535", "Port could not be cast ..."
        raise ConfigError(f"--scheduler = {scheduler!r}: the port is not a port number 0-65535 "
                          f"({exc})") from None
    if parts.scheme not in SCHEMES or not parts.hostname or port is None:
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
    for option, path in (("--tls-cert", cert), ("--tls-ca-file", ca)):
        _check_validity(option, path)
    return TlsFiles(ca, cert, key)


def _decoded(path: str) -> dict[str, Any] | None:
    """The first certificate of a PEM file as the ssl module decodes it (subject, issuer, validity),
    or None where this Python cannot tell (the decoder is CPython's test hook)."""
    decode = getattr(getattr(ssl, "_ssl", None), "_test_decode_cert", None)
    if decode is None:
        return None
    try:
        return decode(path)
    except (ssl.SSLError, OSError, ValueError):
        return None


def _name(decoded: dict[str, Any], key: str) -> str:
    return ", ".join(f"{k}={v}" for rdn in decoded.get(key, ()) for k, v in rdn) or "(none)"


def _check_validity(option: str, path: str) -> None:
    """ConfigError when the certificate of ``path`` is expired or not valid yet: the other side
    refuses it, whatever else is right."""
    decoded = _decoded(path)
    if decoded is None:
        return
    now = time.time()
    try:
        not_before = ssl.cert_time_to_seconds(decoded["notBefore"])
        not_after = ssl.cert_time_to_seconds(decoded["notAfter"])
    except (KeyError, ValueError):
        return
    if now > not_after:
        raise ConfigError(f"{option} = {path!r}: the certificate expired on {decoded['notAfter']}; a TLS peer "
                          "refuses it: give a current certificate signed by the cluster's CA")
    if now < not_before:
        raise ConfigError(f"{option} = {path!r}: the certificate is not valid before {decoded['notBefore']} "
                          "(check this machine's clock or the certificate)")


def refusal_causes(files: TlsFiles) -> str:
    """The likely causes when a TLS scheduler does not take this client, on each side, naming what
    the files show (e.g. a client certificate issued by another CA than --tls-ca-file)."""
    checked = _configured(files)
    cert = _decoded(checked.cert) if checked.cert else None
    ca = _decoded(checked.ca_file) if checked.ca_file else None
    causes = []
    if cert is not None and ca is not None and cert.get("issuer") != ca.get("subject"):
        causes.append(f"most likely: --tls-cert is issued by {_name(cert, 'issuer')}, not by the CA of "
                      f"--tls-ca-file ({_name(ca, 'subject')}), so a scheduler trusting that CA refuses it")
    causes.append("on the scheduler's side: it refuses this client's certificate when the CA it was started "
                  "with (its --tls-ca-file) did not sign --tls-cert")
    causes.append("on this side: the client refuses the scheduler when its certificate is not signed by "
                  "--tls-ca-file or does not name the host of --scheduler")
    causes.append("or nothing listens there with TLS (check the address)")
    return "; ".join(causes)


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

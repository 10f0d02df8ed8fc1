"""``solardeploy report DIR --pdf``: the report printed to ``report.pdf`` by headless Chromium (the
page as a browser prints it: the 3-D view at its first frame, the figures, every table)."""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

#: the browsers tried, in order (Debian's chromium first)
CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


class PdfError(RuntimeError):
    """No Chromium to print with, or Chromium failed: the message says which and what to do."""


def find_chromium() -> str | None:
    """The first headless-capable Chromium on the PATH (or $SOLARDEPLOY_CHROMIUM), None if none."""
    chosen = os.environ.get("SOLARDEPLOY_CHROMIUM")
    if chosen:
        return shutil.which(chosen) or (chosen if Path(chosen).is_file() else None)
    return next((shutil.which(n) for n in CHROMIUM_NAMES if shutil.which(n)), None)


def print_pdf(html: Path, out: Path, timeout: float = 120.0) -> Path:
    """``out`` printed from ``html`` by headless Chromium, written under a temporary name and renamed
    into place; PdfError saying what to install when there is no Chromium, or Chromium's own
    message when it fails."""
    browser = find_chromium()
    if browser is None:
        raise PdfError(f"the PDF needs headless Chromium, and none is installed here (tried "
                           f"{', '.join(CHROMIUM_NAMES)}; or set SOLARDEPLOY_CHROMIUM): {html.name} is "
                           "written, open it in a browser and print it, or install chromium")
    partial = out.with_name(f".{out.name}.{os.getpid()}.partial")
    with tempfile.TemporaryDirectory() as profile:
        proc = subprocess.run([browser, "--headless=new", "--no-sandbox", "--disable-gpu",
                               f"--user-data-dir={profile}", "--no-pdf-header-footer",
                               f"--print-to-pdf={partial}", html.resolve().as_uri()],
                              capture_output=True, text=True, timeout=timeout)
    try:
        if proc.returncode != 0 or not partial.is_file() or partial.stat().st_size == 0:
            raise PdfError(f"Chromium could not print {html}: {proc.stderr.strip()[-500:]}")
        partial.replace(out)
    finally:
        partial.unlink(missing_ok=True)
    return out

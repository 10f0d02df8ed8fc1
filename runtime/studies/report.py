"""Rebuild the report of a finished output folder: ``report.html`` from the files its run.json
records (each checked against its hash), added to the record. The use-case behind ``solardeploy
report`` and the Python API alike."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class ReportResult:
    """The rebuilt report and the record of the run it reports."""

    path: Path
    record: dict
    pdf: Path | None = None  #: report.pdf, when asked for

    @property
    def provenance(self) -> dict:
        origin = self.record.get("provenance", {})
        return origin if isinstance(origin, dict) else {}


def rebuild_report(folder: Path, pdf: bool = False) -> ReportResult:
    """``report.html`` of the finished run in ``folder`` (and with ``pdf`` its print, report.pdf, by
    headless Chromium: RuntimeError saying so where there is none); ValueError (bad input) naming
    the folder and what is wrong when it holds no finished run, or a recorded file is missing,
    changed, not a regular file of the folder or not of its shape."""
    from solardeploy.runtime.report.html import build_report
    from solardeploy.runtime.run_folder import RunFolderError, add_to_record, read_run

    folder = Path(folder)
    try:
        record = read_run(folder)
        path = build_report(folder)
        add_to_record(folder, [path])
        printed = None
        if pdf:
            from solardeploy.modeling.name_tables import REPORT_PDF_FILE
            from solardeploy.runtime.report.pdf import print_pdf

            printed = print_pdf(path, folder / REPORT_PDF_FILE)
            add_to_record(folder, [printed])
    except RunFolderError as exc:
        raise ValueError(f"solardeploy report: {exc}") from None
    return ReportResult(path, record, printed)

"""Figures and reports (matplotlib for static figures)."""

REPORT_KIND = "report"
"""The kind recorded in a report folder's output marker (:data:`robometry.files.OUTPUT_MARKER`)."""

"""Figures and reports (matplotlib for static figures)."""

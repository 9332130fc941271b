"""``rmp report``: a run folder as a self-contained HTML page + a Markdown summary."""

from rmpcli.report.html import build_report

__all__ = ["build_report"]

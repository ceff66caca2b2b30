"""The run report: ``report.md`` with metadata and summary tables and PNG figures."""

from .markdown import write_report  # noqa: F401

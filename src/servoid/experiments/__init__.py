"""Paper studies, Monte Carlo and reports."""

from .metrics import final_error_percent, rms_error, time_to_band
from .paper import PaperStudy, run_paper_study
from .report import reproduce, write_report
from .runner import Job, JobResult, MethodResult, run_jobs

__all__ = ["rms_error", "time_to_band", "final_error_percent", "PaperStudy", "run_paper_study", "reproduce",
           "write_report", "Job", "JobResult", "MethodResult", "run_jobs"]

"""Results: recordings, figures, metrics, run folders and reports."""

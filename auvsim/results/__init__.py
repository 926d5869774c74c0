"""Results: metrics, plots, the Rerun recording, provenance, run folders and reading them back."""

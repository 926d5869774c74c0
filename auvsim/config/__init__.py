"""Configuration: the validated scenario schema."""

"""Configuration: scenarios and the experiment scripts' TOML files, one validation engine."""

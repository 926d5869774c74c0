"""Checks of the plant against closed-form references and published tables."""

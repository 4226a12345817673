"""Onboard estimators: one interface (core), orbit, attitude, battery state of charge, link."""
